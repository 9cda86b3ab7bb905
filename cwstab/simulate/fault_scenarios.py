"""The fault scenarios as data: the built-in scenarios whose sensor misbehaves (issue 21).

Tables in the format of a ``[scenarios.NAME]`` config table with a ``sensor`` sub-table
(:mod:`cwstab.simulate.faults`); :mod:`cwstab.simulate.scenarios` builds them and re-exports both names:

:data:`ANGLE_FAULT_TABLES`
    Faults on the controllers' angle, a built-in (default) scenario on the paper's wing (``step_15lb_faults``).
:data:`IMU_FAULT_TABLES`
    Faults on one IMU of two (imu1's angle and gyro): known by name, never a default.
"""

from __future__ import annotations

import math
from typing import Any

ANGLE_FAULT_TABLES: dict[str, dict[str, Any]] = {
    "step_15lb_faults": {
        "kind": "weight_steps",
        "duration_s": 60.0,
        "times_s": [10.0],
        "weights_lb": [15.0],
        "sensor": {
            "nan_bursts": {"times_s": [12.0], "durations_s": [1.0]},
            "spikes": {"times_s": [20.0], "values_rad": [1e30]},
        },
        "description": "step_15lb with a faulty IMU: NaN for 1 s from t = 12 s and a 1e30 rad spike at t = 20 s",
    },
}
"""The built-in fault scenario on the controllers' angle (the last of
:data:`cwstab.simulate.scenarios.BUILTIN_TABLES`)."""

_STEP = {"kind": "weight_steps", "duration_s": 60.0, "times_s": [10.0], "weights_lb": [15.0]}
IMU_FAULT_TABLES: dict[str, dict[str, Any]] = {
    "step_15lb_imu1_stuck": {
        **_STEP,
        "sensor": {
            "stuck": {"times_s": [11.0, 11.0], "durations_s": [10.0, 10.0], "imu": 1, "channel": ["angle", "rate"]}
        },
        "description": "step_15lb; imu1 (angle and gyro) stuck at its last value for 10 s from t = 11 s",
    },
    "step_15lb_imu1_drift": {
        **_STEP,
        "sensor": {"drifts": {"times_s": [11.0], "rates_per_s": [math.radians(0.5)], "imu": 1}},
        "description": "step_15lb; imu1's angle drifts at 0.5 °/s from t = 11 s to the end",
    },
    "step_15lb_imu1_nan": {
        **_STEP,
        "sensor": {
            "nan_bursts": {"times_s": [11.0, 11.0], "durations_s": [2.0, 2.0], "imu": 1, "channel": ["angle", "rate"]}
        },
        "description": "step_15lb; imu1 (angle and gyro) NaN for 2 s from t = 11 s",
    },
    "step_15lb_gyro1_bias": {
        **_STEP,
        "sensor": {"bias_steps": {"times_s": [11.0], "values_rad": [math.radians(1.0)], "imu": 1, "channel": "rate"}},
        "description": "step_15lb; imu1's gyro bias steps by 1 °/s at t = 11 s (to the end)",
    },
}
"""The two-IMU fault scenarios of issue 21 (docs/safety.md): known by name, never a default (they need two
IMUs in ``[sensors]``; on one IMU a run of them is the one-line error of
:meth:`cwstab.simulate.faults.SensorFaults.check`)."""
