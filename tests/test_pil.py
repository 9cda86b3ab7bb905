"""Processor-in-the-loop: the exported controller cross-compiled for a Cortex-M4F, run in QEMU, closes the loop.

For the default design, both builds (unconstrained, constrained; float32, -Os, hard float): the
closed loop of step_15lb, step_30lb and step_15lb with a NaN burst at 12 s and a 1e30 spike at
20 s, with the Python plant, the target answering over its UART. The target's commands equal the
Python controller's on the same readings to 1e-3·τmax; the fault run keeps the command finite and
within ±τmax and counts the rejections; every step's instruction count is measured. The
footprint image stays within the issue's limits and contains no allocator. Without QEMU or the
cross compiler the tests fail with the install command (mk/pil.mk installs them for `make test`).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects

from cwstab.config import Settings
from cwstab.controllers.registry import c_variants
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import CController, compile_shared, find_daqp_sources
from cwstab.export.firmware import APT_PACKAGES, build_firmware
from cwstab.model import RollModel
from cwstab.simulate.scenarios import select_scenarios
from cwstab.verify.pil import QEMU, SUITE, PilRun, build_pil_image, export_design, run_pil

LIMITS = {"mpc_unconstrained": (4096, 1024), "mpc_constrained": (16384, 8192)}
"""(flash, RAM) limits of issue 13, bytes; RAM = data + bss + the stack the PIL run measured."""

pytestmark = [pytest.mark.slow, pytest.mark.c, pytest.mark.pil]  # cross-compiles and runs QEMU


def _require_tools() -> None:
    missing = [t for t in (QEMU, "arm-none-eabi-gcc") if shutil.which(t) is None]
    if missing:
        pytest.fail(
            f"{', '.join(missing)} not found: install with `apt-get install qemu-system-arm {' '.join(APT_PACKAGES)}` "
            "(`make test` does it through mk/pil.mk when apt-get is available)"
        )


@pytest.fixture(scope="module")
def design() -> EstimationMPCDesign:
    return design_estimation_mpc(RollModel.nominal(), Settings())


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory, design: EstimationMPCDesign) -> Path:
    _require_tools()
    return export_design(design, tmp_path_factory.mktemp("pil-export"))


@pytest.fixture(scope="module")
def csrc() -> Path:
    found = find_daqp_sources()
    if found is None:
        pytest.fail("DAQP C sources missing: run `make daqp` (or set CWSTAB_DAQP_SRC)")
    return found


@pytest.fixture(scope="module")
def runs(export: Path, csrc: Path, design: EstimationMPCDesign) -> dict[tuple[bool, str], PilRun]:
    s = Settings()
    scenarios = {sc.name: sc for sc in select_scenarios(s)}
    out = {}
    for constrained in (False, True):
        elf = build_pil_image(export, csrc, constrained=constrained)
        for name in SUITE:
            run = run_pil(design, elf, scenarios[name], s, constrained=constrained)
            out[(constrained, run.scenario)] = run
    return out


@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_pil_matches_python(runs: dict[tuple[bool, str], PilRun], constrained: bool) -> None:
    mine = {k[1]: r for k, r in runs.items() if k[0] is constrained}
    assert set(mine) == {"step_15lb", "step_30lb", "step_15lb_faults"}
    for name, run in mine.items():
        s = run.summary()
        print(f"\n{name} {run.variant}: {s}")
        assert s["steps"] == len(run.result.t) > 500
        assert s["all_finite"]
        assert s["max_abs_tau_Nm"] <= run.tau_max
        assert run.max_err <= 1e-3 * run.tau_max, f"{name}: {run.max_err / run.tau_max:.2e} tau_max"
        assert s["qp_fallbacks"] == 0
        assert s["instructions_max"] > 100  # the counter counts: a step is hundreds of instructions at least
        if constrained:
            assert s["iterations_max"] >= 1
        expected_rejections = 11 if run.faults else 0  # 10 NaN readings + the spike
        assert s["rejected"] == expected_rejections
    # the constrained controller is the QP one: it executes several times the explicit law's instructions
    if constrained:
        unc = runs[(False, "step_30lb")].instructions
        assert np.median(mine["step_30lb"].instructions) > 3 * np.median(unc)


def test_pil_matches_host_c(
    runs: dict[tuple[bool, str], PilRun], export: Path, csrc: Path, tmp_path: Path, daqp_objects: DaqpObjects
) -> None:
    """The target's commands are the host float32 C's on the same readings, bit for bit.

    Same sources, same DAQP, the same LDP (precomputed on the host for the target), IEEE float
    arithmetic without contraction on both (-std=c99), the double-float sums exact on both (a fused
    multiply-add on the Cortex-M4F, Dekker's product on the host): -Os on the target and -O2 on the
    host must not change a bit.
    """
    for constrained in (False, True):
        d = tmp_path / ("con" if constrained else "unc")
        shutil.copytree(export, d, ignore=shutil.ignore_patterns("pil", "firmware"))
        with daqp_objects.lock() as cache:
            lib = compile_shared(d, csrc, double=False, constrained=constrained, daqp_cache=cache)
        host = CController(lib)
        try:
            for (con, name), run in runs.items():
                if con is not constrained:
                    continue
                host.reset()
                tau_host = np.array([host.step(float(y)) for y in run.readings])
                np.testing.assert_array_equal(run.result.tau_cmd, tau_host, err_msg=f"{name} {run.variant}")
        finally:
            host.close()


def test_pil_fault_run_settles_and_stays_bounded(runs: dict[tuple[bool, str], PilRun]) -> None:
    for constrained in (False, True):
        r = runs[(constrained, "step_15lb_faults")].result
        ok = runs[(constrained, "step_15lb")].result
        assert np.all(np.isfinite(r.tau_cmd))
        assert np.max(np.abs(r.tau_cmd)) <= r.tau_max
        after = r.t >= 20.0
        assert np.max(np.abs(r.tip[after] - ok.tip[after])) < 0.01  # the spike costs less than 1 cm at the tip
        assert abs(r.tip[-1] - ok.tip[-1]) < 1e-3  # and the loop settles where the fault-free one does


def test_footprint_within_limits_and_no_heap(
    export: Path, csrc: Path, runs: dict[tuple[bool, str], PilRun], tmp_path: Path
) -> None:
    fp = build_firmware(export, csrc, variants=c_variants(), install=False)
    print("\n" + str(fp))
    for v in fp.variants:
        assert v.allocator == (), f"{v.name}: allocator linked: {v.allocator}"
        stack = max(r.summary()["stack_peak_bytes"] for k, r in runs.items() if (k[0] is (v.name == "mpc_constrained")))
        flash_max, ram_max = LIMITS[v.name]
        ram = v.ram + int(stack)  # type: ignore[call-overload]
        print(
            f"{v.name}: flash {v.flash} B (limit {flash_max}), RAM {v.ram} + stack {stack} = {ram} B (limit {ram_max})"
        )
        assert ram <= ram_max
        assert v.flash <= flash_max
