"""Shared pieces of the IMU tests: garbage readings, the PIL set-up and the both-IMUs-lost fault table."""

from __future__ import annotations

import math
import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import find_daqp_sources
from cwstab.export.firmware import APT_PACKAGES
from cwstab.model import RollModel
from cwstab.simulate.fault_scenarios import IMU_FAULT_TABLES
from cwstab.validate import FloatArray
from cwstab.verify.pil import QEMU, export_design

SPECIALS = (math.nan, math.inf, -math.inf, 1e30, -1e30, 1e-40, 3.0, -0.0)
"""Readings a broken sensor or bus may deliver (rad or rad/s)."""


def corrupt(
    y: FloatArray,
    a: int,
    cols: list[int],
    kind: int,
    rng: np.random.Generator,
    *,
    double: bool,
    special_max: int,
    stuck_max: int,
) -> None:
    """Corrupt ``y[a:, cols]`` in place: ``kind`` 0 a special value for up to ``special_max`` samples, 1 stuck for
    5 to ``stuck_max`` samples, 2 five random bit patterns (float64 or float32 as the C receives), 3 clean."""
    for col in cols:
        if kind == 0:
            y[a : a + int(rng.integers(1, special_max)), col] = SPECIALS[int(rng.integers(0, len(SPECIALS)))]
        elif kind == 1:
            y[a : a + int(rng.integers(5, stuck_max)), col] = y[a, col]
        elif kind == 2:
            fmt, width = ("<d", 64) if double else ("<f", 32)
            for i in range(a, a + 5):
                bits = int(rng.integers(0, 2**width, dtype=np.uint64))
                y[i, col] = struct.unpack(fmt, bits.to_bytes(width // 8, "little"))[0]


def as_received(y: FloatArray, double: bool) -> FloatArray:
    """``y`` as the C build receives it: unchanged in double, rounded to float32 (overflow to ±inf) in float."""
    if double:
        return y
    with np.errstate(over="ignore", invalid="ignore"):
        return y.astype(np.float32).astype(float)


def pil_setup(
    settings: Settings, tmp_path_factory: pytest.TempPathFactory, name: str
) -> tuple[EstimationMPCDesign, Path, Path]:
    """The nominal wing's design for ``settings``, exported to a fresh directory, and the DAQP sources; a clear
    failure when QEMU, the cross compiler or the sources are missing."""
    missing = [t for t in (QEMU, "arm-none-eabi-gcc") if shutil.which(t) is None]
    if missing:
        pytest.fail(f"{', '.join(missing)} not found: `apt-get install qemu-system-arm {' '.join(APT_PACKAGES)}`")
    csrc = find_daqp_sources()
    if csrc is None:
        pytest.fail("DAQP C sources missing: run `make daqp` (or set CWSTAB_DAQP_SRC)")
    design = design_estimation_mpc(RollModel.nominal(), settings)
    return design, export_design(design, tmp_path_factory.mktemp(name)), csrc


def both_imus_lost() -> dict[str, Any]:
    """``step_15lb_imu1_nan`` with every channel of both IMUs NaN from 14 s for 5 s."""
    return {
        **IMU_FAULT_TABLES["step_15lb_imu1_nan"],
        "sensor": {
            "nan_bursts": {
                "times_s": [14.0] * 4,
                "durations_s": [5.0] * 4,
                "imu": [0, 0, 1, 1],
                "channel": ["angle", "rate", "angle", "rate"],
            }
        },
    }
