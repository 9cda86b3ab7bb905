"""What each sensor set buys the constrained MPC on the paper's wing (issue 21, ``make bench``).

Sets: today's default (pole placement on the angle at 10 Hz) and the IMU estimator (``[observer] sensors =
"all"``, a Kalman predictor with R = the sensors' true σ²) on the angle at 10 Hz, angle + gyro at 10 Hz, the angle at
100 Hz and angle + gyro at 100 Hz. Angle σ 0.1° per sample; the gyro's σ is the PX4 test logs' (0.0099 °/s at
10 Hz, docs/identify.md), 0.0099·√10 = 0.0313 °/s per sample at 100 Hz (white noise). Each IMU set's one tuning
knob, the wind torque's random walk q (N·m)² per control period, is the grid value with the shortest 15 lb
settle whose torque chatter (the torque's standard deviation over the last 15 s of that run) stays within
today's default's — every set held to the same chatter, as the issue asks. Then every step-like scenario and
the cosine gust, settle and peak against the default.

``python bench/bench_sensors.py`` (about 2 min on one core).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace

import numpy as np

from cwstab.compare.run import run_compare
from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.model import RollModel

SIGMA = math.radians(0.1)
GYRO_10HZ = 0.0099
SCENARIOS = ("step_15lb", "step_25lb", "step_30lb", "square_gust_15lb", "wind_profile", "cosine_gust")
Q_GRID = (1e2, 3e2, 1e3, 3e3, 1e4)
CONTROLLER = "mpc_constrained"
SETS: dict[str, SensorSettings] = {
    "angle 10 Hz": SensorSettings(),
    "angle+gyro 10 Hz": SensorSettings(imu=(ImuSettings(channels=("angle", "rate"), rate_sigma_deg_s=GYRO_10HZ),)),
    "angle 100 Hz": SensorSettings(imu=(ImuSettings(channels=("angle",), rate_hz=100.0),)),
    "angle+gyro 100 Hz": SensorSettings(
        imu=(ImuSettings(channels=("angle", "rate"), rate_hz=100.0, rate_sigma_deg_s=GYRO_10HZ * math.sqrt(10.0)),)
    ),
}


def base() -> Settings:
    """The wing's defaults with the DAQP QP path (the same QP as cvxpy's, faster)."""
    s = Settings()
    return replace(s, mpc=replace(s.mpc, qp_backend="daqp"))


def imu(sensors: SensorSettings, q: float) -> Settings:
    """The IMU estimator on ``sensors`` with wind random walk ``q`` (N·m)² per control period."""
    s = base()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, q))
    return replace(s, observer=obs, sensors=sensors)


def run(settings: Settings, scenarios: tuple[str, ...]) -> dict[str, tuple[float, float, float]]:
    """Per scenario: settle (s), peak tip (m), chatter (N·m: the torque's std over the last 15 s)."""
    r = run_compare(RollModel.nominal(), settings, scenarios=list(scenarios), controllers=[CONTROLLER], workers=1)
    out = {}
    for name in scenarios:
        m, res = r.metrics[(name, CONTROLLER)], r.runs[(name, CONTROLLER)]
        chatter = float(np.std(res.tau_cmd[res.t > res.t[-1] - 15.0]))
        out[name] = (m.settling_time_s, m.peak_tip_m, chatter)
    return out


def main() -> int:
    """Print the tuning and the comparison tables."""
    t0 = time.perf_counter()
    today = run(base(), SCENARIOS)
    cap = today["step_15lb"][2]
    print(f"default (pole placement, angle 10 Hz): step_15lb chatter {cap:.1f} N·m — the cap of every set\n")
    print("| sensor set | q (N·m)² | step_15lb settle (s) | chatter (N·m) |\n|---|---|---|---|")
    chosen: dict[str, float] = {}
    for name, sens in SETS.items():
        best: tuple[float, float] | None = None
        for q in Q_GRID:
            t, _, ch = run(imu(sens, q), ("step_15lb",))["step_15lb"]
            print(f"| {name} | {q:g} | {t:.1f} | {ch:.1f}{'' if ch <= cap else ' (over the cap)'} |")
            if ch <= cap and (best is None or t < best[0]):
                best = (t, q)
        if best is not None:
            chosen[name] = best[1]
    print("\n| scenario | default settle / peak | " + " | ".join(f"{n} (q {chosen[n]:g})" for n in chosen) + " |")
    print("|---|---|" + "---|" * len(chosen))
    results = {n: run(imu(SETS[n], q), SCENARIOS) for n, q in chosen.items()}
    for sc in SCENARIOS:
        t0s, p0, _ = today[sc]
        cells = []
        for n in chosen:
            t, p, _ = results[n][sc]
            cells.append(f"{t:.1f} s ({(t / t0s - 1) * 100:+.0f} %) / {p * 100:.1f} cm")
        print(f"| {sc} | {t0s:.1f} s / {p0 * 100:.1f} cm | " + " | ".join(cells) + " |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
