"""The IMU estimator's C on the emulated Cortex-M4F: the PIL feeds the fast steps between the control steps.

Angle + gyro of one IMU at 100 Hz (10 fast steps per 10 Hz control step), float32, -Os, hard float: the
constrained build in QEMU, in closed loop with the Python plant on ``step_15lb_faults`` (a NaN burst, a 1e30
spike), equals the Python controller in the same closed loop to 1e-3·τmax; every fast step's and control step's
instructions are measured; the footprint of both builds stays within issue 13's limits (constrained 16 kB flash /
8 kB RAM with the stack) and links no allocator.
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
from cwstab.controllers.registry import c_variants
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.export.firmware import build_firmware
from cwstab.simulate.scenarios import select_scenarios
from cwstab.verify.pil import build_pil_image, run_pil

pytestmark = [pytest.mark.slow, pytest.mark.c, pytest.mark.pil]  # cross-compiles and runs QEMU

LIMITS = {"mpc_unconstrained": (4096, 1024), "mpc_constrained": (16384, 8192)}
"""(flash, RAM) limits of issue 13, bytes (tests/test_pil.py); RAM = data + bss + the PIL's peak stack."""


def imu_settings() -> Settings:
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=math.radians(0.1) ** 2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=("angle", "rate"), rate_hz=100.0)
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu,)))


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[EstimationMPCDesign, Path, Path]:
    return pil_setup(imu_settings(), tmp_path_factory, "imu-pil")


def test_pil_runs_the_fast_steps_and_matches_python(setup: tuple[EstimationMPCDesign, Path, Path]) -> None:
    design, export, csrc = setup
    s = imu_settings()
    sc = next(x for x in select_scenarios(s) if x.name == "step_15lb_faults")
    # its first 30 s: the step at 10 s, the NaN burst at 12 s, the spike at 20 s and 10 s after it (the rest of the
    # 60 s run is the settled tail, the same arithmetic on every sample; tests/test_imu_c.py compares whole scenarios)
    sc = replace(sc, duration_s=30.0)
    elf = build_pil_image(export, csrc, constrained=True)
    run = run_pil(design, elf, sc, s, constrained=True)
    summary = run.summary()
    print(f"\n{summary}")
    tau = run.result.tau_cmd
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= design.tau_max)
    assert run.max_err <= 1e-3 * design.tau_max
    assert summary["rejected"] == run.result.rejected_samples > 0  # the faults reached the target's gates
    assert summary["fast_samples"] == 1 + 10 * (len(tau) - 1)  # t_0's sample, then 10 per period
    assert 0 < int(summary["fast_instructions_max"]) < 20_000  # type: ignore[call-overload]
    assert summary["qp_fallbacks"] == 0


def test_imu_footprint_within_limits_and_no_heap(setup: tuple[EstimationMPCDesign, Path, Path]) -> None:
    _design, export, csrc = setup
    fp = build_firmware(export, csrc, variants=c_variants(), install=False)
    print("\n" + str(fp))
    for v in fp.variants:
        flash_max, ram_max = LIMITS[v.name]
        assert v.allocator == (), f"{v.name}: allocator linked: {v.allocator}"
        assert v.flash <= flash_max, v.name
        assert v.ram + 512 <= ram_max, v.name  # 512 B: above the PIL's peak stack (428 B constrained)
