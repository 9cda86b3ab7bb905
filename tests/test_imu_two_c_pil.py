"""Two IMUs on the emulated Cortex-M4F: the PIL runs the cross-IMU isolation, and the image fits issue 13's limits.

Two IMUs at 100 Hz, angle + gyro each (tests/test_imu_two_c.py's settings), float32, -Os, hard float: the
constrained build in QEMU, in closed loop with the Python plant on ``step_15lb_imu1_nan`` (imu1 NaN for 2 s from
t = 11 s: isolated, then re-admitted), cut at 16 s, equals the Python controller in the same closed loop to
1e-3·τmax with the same isolated IMU at every control sample and the same counts; the fast and control steps'
instructions are measured; the footprint of both builds stays within 16 kB flash / 8 kB RAM (constrained, with
the stack) and links no allocator.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from imu_helpers import pil_setup

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.controllers.registry import c_variants
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.export.firmware import build_firmware
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import known_scenarios
from cwstab.verify.pil import build_pil_image, run_pil

pytestmark = [pytest.mark.slow, pytest.mark.c, pytest.mark.pil]  # cross-compiles and runs QEMU

LIMITS = {"mpc_unconstrained": (4096, 1024), "mpc_constrained": (16384, 8192)}
"""(flash, RAM) limits of issue 13, bytes (tests/test_pil.py); RAM = data + bss + the PIL's peak stack."""
STACK = 512
"""Above the two-IMU PIL's peak stack (444 B constrained, measured), bytes."""


def two_imus() -> Settings:
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=math.radians(0.1) ** 2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=("angle", "rate"), rate_hz=100.0, rate_sigma_deg_s=0.0313)
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu,) * 2))


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[EstimationMPCDesign, Path, Path]:
    design, out, csrc = pil_setup(two_imus(), tmp_path_factory, "two-imu-pil")
    assert design.sensing is not None
    assert design.sensing.isolation is not None
    return design, out, csrc


def test_pil_isolates_and_readmits_as_python(setup: tuple[EstimationMPCDesign, Path, Path]) -> None:
    design, export, csrc = setup
    s = two_imus()
    sc = replace(known_scenarios(s, design.model)["step_15lb_imu1_nan"], duration_s=16.0)
    elf = build_pil_image(export, csrc, constrained=True)
    run = run_pil(design, elf, sc, s, constrained=True)
    summary = run.summary()
    print(f"\n{summary}")
    py = simulate(EstimationMPC(design, DaqpQP(design.qp)), make_plant(design.model, s, design.Ts), sc, s)
    tau = run.result.tau_cmd
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= design.tau_max)
    assert run.max_err <= 1e-3 * design.tau_max
    assert run.result.imu_isolated is not None
    assert py.imu_isolated is not None
    assert np.array_equal(run.result.imu_isolated, py.imu_isolated)  # the same IMU at every control sample
    assert (summary["imu_isolations"], summary["imu_recoveries"]) == (py.imu_isolations, py.imu_recoveries) == (1, 1)
    assert (summary["imu_isolations_python"], summary["imu_recoveries_python"]) == (1, 1)
    assert summary["rejected"] == py.rejected_samples > 0
    assert summary["fast_samples"] == 1 + 10 * (len(tau) - 1)
    assert 0 < int(summary["fast_instructions_max"]) < 20_000  # type: ignore[call-overload]
    assert summary["qp_fallbacks"] == 0
    assert int(summary["stack_peak_bytes"]) < STACK  # type: ignore[call-overload]


def test_two_imu_footprint_within_limits_and_no_heap(setup: tuple[EstimationMPCDesign, Path, Path]) -> None:
    _design, export, csrc = setup
    fp = build_firmware(export, csrc, variants=c_variants(), install=False)
    print("\n" + str(fp))
    for v in fp.variants:
        flash_max, ram_max = LIMITS[v.name]
        assert v.allocator == (), f"{v.name}: allocator linked: {v.allocator}"
        assert v.flash <= flash_max, v.name
        assert v.ram + STACK <= ram_max, v.name
