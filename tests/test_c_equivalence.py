"""The exported C controller does what the Python controller does, step by step, on identical inputs.

For two designs (the default settings, and a stress design whose input and output bounds bind),
every compare scenario and several IMU-noise seeds the Python EstimationMPC runs in closed loop
against the Python plant; its measurement sequence is then fed to the compiled C controller
(ctypes), and the two command sequences are compared sample by sample. The constrained C
controller (DAQP's C sources) is compared with the Python controller on the DAQP path. The
sanitizer build (ASan + UBSan) runs through ``tests/c_harness.c`` over stdin/stdout.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects

from cwstab.config import ObserverSettings, Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import ExportError
from cwstab.export.c_build import (
    SOURCES,
    CController,
    compile_harness,
    compile_shared,
    require_daqp_sources,
)
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios

pytestmark = [pytest.mark.slow, pytest.mark.c]  # minutes of closed-loop runs / C builds (still part of make test)

HARNESS = Path(__file__).with_name("c_harness.c")
TOL = {False: 1e-3, True: 1e-9}  # × τmax, float32 / double
CONFIGS = ("default", "stress", "stress_blocked", "ramp")
"""The default settings (move blocking on); a stress design whose constraints bind (r_torque 0.1,
θmax 0.005 rad) with every move free and every output constrained; the same with the default
move blocking and constraint horizon; the ramp wind model (4 observer states, the γ_r column of Φz)
with a fractional delay (the B1 tap)."""
SEEDS = {"default": (0, 1, 2), "stress": (0, 1), "stress_blocked": (0, 1), "ramp": (0, 1)}
RAMP = ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=2.0)
"""The ramp observer of the equivalence runs (the poles of tests/test_ramp_observer.py)."""
Run = tuple[str, int, np.ndarray, np.ndarray, int]  # scenario, seed, measurements, Python commands, fallbacks


def config_settings(name: str) -> Settings:
    base = Settings()
    if name == "stress":
        return replace(base, mpc=replace(base.mpc, r_torque=0.1, theta_max_rad=0.005, blocks=(), constraint_horizon=0))
    if name == "stress_blocked":
        return replace(base, mpc=replace(base.mpc, r_torque=0.1, theta_max_rad=0.005))
    if name == "ramp":
        return replace(base, observer=RAMP)
    return base


def config_model(name: str) -> RollModel:
    return replace(RollModel.nominal(), Td=0.95) if name == "ramp" else RollModel.nominal()


@pytest.fixture(scope="module")
def designs() -> dict[str, EstimationMPCDesign]:
    return {c: design_estimation_mpc(config_model(c), config_settings(c)) for c in CONFIGS}


@pytest.fixture(scope="module")
def export_dirs(
    tmp_path_factory: pytest.TempPathFactory, designs: dict[str, EstimationMPCDesign]
) -> dict[tuple[str, bool], Path]:
    dirs = {}
    for cfg, design in designs.items():
        for double in (False, True):
            out = tmp_path_factory.mktemp(f"{cfg}-{'double' if double else 'float'}")
            (out / HEADER_NAME).write_text(render_gains_header(design, "test-digest", double=double))
            write_controller_sources(out, double=double)
            dirs[(cfg, double)] = out
    return dirs


@pytest.fixture(scope="module")
def libs(
    export_dirs: dict[tuple[str, bool], Path], daqp_src: Path, daqp_objects: DaqpObjects
) -> dict[tuple[str, bool, bool], Path]:
    """(config, constrained, double) → shared library; compiled with -Werror and the strict warnings."""
    with daqp_objects.lock() as cache:
        return {
            (cfg, con, dbl): compile_shared(out, daqp_src, double=dbl, constrained=con, daqp_cache=cache)
            for (cfg, dbl), out in export_dirs.items()
            for con in (False, True)
        }


def _python_runs(design: EstimationMPCDesign, cfg: str, constrained: bool) -> list[Run]:
    runs = []
    for seed in SEEDS[cfg]:
        s = config_settings(cfg)
        s = replace(s, noise=replace(s.noise, seed=seed))
        # every scenario, the built-in sensor-fault one too (the C runs the same gate: docs/export.md)
        for sc in select_scenarios(s):
            ctrl = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
            r = simulate(ctrl, make_plant(design.model, s, design.Ts), sc, s)
            runs.append((sc.name, seed, r.theta_meas.copy(), r.tau_cmd.copy(), r.qp_fallbacks))
    return runs


@pytest.fixture(scope="module")
def py_runs(designs: dict[str, EstimationMPCDesign]) -> dict[tuple[str, bool], list[Run]]:
    return {(cfg, con): _python_runs(designs[cfg], cfg, con) for cfg in CONFIGS for con in (False, True)}


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
@pytest.mark.parametrize("cfg", CONFIGS)
def test_c_matches_python_step_by_step(
    libs: dict[tuple[str, bool, bool], Path],
    py_runs: dict[tuple[str, bool], list[Run]],
    designs: dict[str, EstimationMPCDesign],
    cfg: str,
    constrained: bool,
    double: bool,
) -> None:
    design = designs[cfg]
    c = CController(libs[(cfg, constrained, double)])
    assert c.constrained is constrained
    worst, where, n_steps, saturated = 0.0, "", 0, 0
    try:
        for name, seed, meas, tau_py, fb_py in py_runs[(cfg, constrained)]:
            c.reset()
            tau_c = np.array([c.step(float(y)) for y in meas])
            err = float(np.max(np.abs(tau_c - tau_py)))
            if err > worst:
                worst, where = err, f"{name} seed {seed}"
            n_steps += len(meas)
            saturated += int(np.sum(np.abs(tau_py) >= design.tau_max * (1 - 1e-9)))
            assert c.qp_fallbacks == fb_py == 0
    finally:
        c.close()
    prec = "double" if double else "float32"
    kind = "constrained" if constrained else "unconstrained"
    print(
        f"\nmax |tau_C - tau_Py| ({cfg}, {kind}, {prec}): {worst:.3e} N*m = {worst / design.tau_max:.3e} tau_max "
        f"at {where}; {n_steps} steps, {saturated} saturated"
    )
    assert n_steps > 8000
    if cfg.startswith("stress") or cfg == "ramp":
        assert saturated > 100  # the runs exercise the saturation and the QP's active bounds
    if cfg == "ramp":
        assert design.aug.n == 4
        assert design.mpc.gamma_rate is not None
        assert design.dm.n_buffer > design.dm.kd
    assert worst < TOL[double] * design.tau_max


def test_constrained_differs_from_unconstrained(
    py_runs: dict[tuple[str, bool], list[Run]], designs: dict[str, EstimationMPCDesign]
) -> None:
    """The constrained comparison is not the unconstrained one again: the QP changes the commands."""
    pairs = zip(py_runs[("stress", False)], py_runs[("stress", True)], strict=True)
    diff = max(float(np.max(np.abs(a[3] - b[3]))) for a, b in pairs)
    assert diff > 1e-2 * designs["stress"].tau_max


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_sanitized_harness(
    export_dirs: dict[tuple[str, bool], Path],
    daqp_src: Path,
    daqp_objects: DaqpObjects,
    py_runs: dict[tuple[str, bool], list[Run]],
    designs: dict[str, EstimationMPCDesign],
    double: bool,
) -> None:
    """ASan + UBSan build of both variants (stress design), driven over stdin: clean exit, Python's commands."""
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "halt_on_error=1"}
    tau_max = designs["stress"].tau_max
    for constrained in (False, True):
        with daqp_objects.lock() as cache:
            exe = compile_harness(
                export_dirs[("stress", double)],
                daqp_src,
                HARNESS,
                double=double,
                constrained=constrained,
                sanitize=True,
                daqp_cache=cache,
            )
        runs = [r for r in py_runs[("stress", constrained)] if r[1] == 0 and r[0] in ("step_30lb", "cosine_gust")]
        assert len(runs) == 2
        for name, _seed, meas, tau_py, _fb in runs:
            text = "\n".join(f"{y:.17g}" for y in meas) + "\n"
            p = subprocess.run(
                [str(exe)], input=text, capture_output=True, text=True, env=env, timeout=120, check=False
            )
            assert p.returncode == 0, f"{exe.name} on {name}: {p.stderr[-2000:]}"
            assert "runtime error" not in p.stderr
            assert "AddressSanitizer" not in p.stderr
            lines = p.stdout.split("\n")
            assert lines[len(meas)] == "fallbacks 0"
            tau_c = np.array([float(v) for v in lines[: len(meas)]])
            assert np.max(np.abs(tau_c - tau_py)) < TOL[double] * tau_max


def test_controller_object_uses_no_malloc_or_libm(
    export_dirs: dict[tuple[str, bool], Path], daqp_src: Path, daqp_objects: DaqpObjects
) -> None:
    """The controller's own object references no allocator and no libm (DAQP's are its own)."""
    from cwstab.export.c_build import build_objects

    for constrained in (False, True):
        out = export_dirs[("default", False)]
        with daqp_objects.lock() as cache:
            obj = build_objects(out, daqp_src, double=False, constrained=constrained, daqp_cache=cache)[0]
        undefined = set(
            subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout.split()
        )
        assert not undefined & {"malloc", "calloc", "realloc", "free", "sqrt", "sqrtf", "fabs", "pow", "exp"}
        if not constrained:
            assert undefined <= {"U", "memset", "memmove", "memcpy"}  # gcc turns the buffer shift into memmove


def test_sources_are_deterministic(tmp_path: Path) -> None:
    for double in (False, True):
        a, b = tmp_path / f"a{double}", tmp_path / f"b{double}"
        a.mkdir()
        b.mkdir()
        pa, pb = write_controller_sources(a, double=double), write_controller_sources(b, double=double)
        assert [p.name for p in pa] == [p.name for p in pb]
        assert [p.name for p in pa][: len(SOURCES)] == list(SOURCES)
        for x, y in zip(pa, pb, strict=True):
            assert x.read_bytes() == y.read_bytes()
    assert (tmp_path / "aFalse" / "cwstab_build.mk").read_text() != (tmp_path / "aTrue" / "cwstab_build.mk").read_text()


def test_missing_daqp_and_header_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="DAQP C sources not found"):
        require_daqp_sources(tmp_path / "nowhere")
    write_controller_sources(tmp_path, double=False)
    with pytest.raises(ExportError, match=r"cwstab_gains\.h"):
        compile_shared(tmp_path, None, double=False, constrained=False)


def test_precision_mismatch_is_a_compile_error(export_dirs: dict[tuple[str, bool], Path], daqp_src: Path) -> None:
    """A float header with DAQP in double precision (the classic integration mistake) does not compile."""
    out = export_dirs[("default", False)]
    cmd = ["gcc", "-std=c99", "-fsyntax-only", "-I", str(out), "-I", str(daqp_src / "include")]
    cmd += ["-DCWSTAB_CONSTRAINED=1", str(out / "cwstab_controller.c")]
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert p.returncode != 0
    assert "precision must match" in p.stderr
