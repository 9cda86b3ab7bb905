"""What each sensor set buys the constrained MPC on the paper's wing (issue 21, ``make bench``).

Sets: today's default (pole placement on the angle at 10 Hz) and the IMU estimator (``[observer] sensors =
"all"``, a Kalman predictor with R = the sensors' true σ²) on the angle at 10 Hz, angle + gyro at 10 Hz, the angle at
100 Hz and angle + gyro at 100 Hz. Angle σ 0.1° per sample; the gyro's σ is the PX4 test logs' (0.0099 °/s at
10 Hz, docs/identify.md), 0.0099·√10 = 0.0313 °/s per sample at 100 Hz (white noise). Each IMU set's one tuning
knob, the wind torque's random walk q (N·m)² per control period, is the grid value with the shortest 15 lb
settle whose torque chatter (the torque's standard deviation over the last 15 s of that run) stays within
today's default's — every set held to the same chatter, as the issue asks. Then every step-like scenario and
the cosine gust, settle and peak against the default.

Each candidate is also reviewed: the issue's tuning grid (J, K, B ±10 %, Td ±1 sample — wider than the
identified 99 % intervals), the review's default grid (±30 %, ±2 samples), the gain and delay margins; the
"robust" choice is the fastest with every plant of the tuning grid stable.

``python bench/bench_sensors.py`` (several minutes on one core).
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
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.margins import delay_margin, gain_margins, robustness_grid
from cwstab.model import RollModel

SIGMA = math.radians(0.1)
GYRO_10HZ = 0.0099
SCENARIOS = ("step_15lb", "step_25lb", "step_30lb", "square_gust_15lb", "wind_profile", "cosine_gust")
Q_GRID = (1.0, 10.0, 1e2, 3e2, 1e3)
QV_GRID = (0.0, 1e-6)
WF_GRID = (0.3, 1.0)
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


def imu(sensors: SensorSettings, q: float, qv: float = 0.0, wf: float = 0.3) -> Settings:
    """The IMU estimator on ``sensors``: wind random walk ``q`` (N·m)² and rate noise ``qv`` (rad/s)² per control
    period, wind filter ``wf`` s."""
    s = base()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, qv, q), wind_filter_tau_s=wf)
    return replace(s, observer=obs, sensors=sensors)


TUNING_FACTORS = (0.9, 1.0, 1.1)
"""The issue's tuning grid: J, K, B within ±10 % (the identified 99 % intervals are narrower), Td ±1 sample."""
TUNING_TD = (-1.0, 0.0, 1.0)


def robustness(settings: Settings) -> tuple[int, int, float, float]:
    """(unstable plants of the ±10 %/±1-sample tuning grid, of the review's default ±30 %/±2-sample grid, upper gain
    margin, delay margin s)."""
    d = design_estimation_mpc(RollModel.nominal(), settings)
    tuning = robustness_grid(d, TUNING_FACTORS, TUNING_TD).n_unstable
    return tuning, robustness_grid(d).n_unstable, gain_margins(d)[0], delay_margin(d)[0]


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
    """Print the search and the comparison tables."""
    t0 = time.perf_counter()
    today = run(base(), SCENARIOS)
    cap = today["step_15lb"][2]
    t0n, n0, g0, d0 = robustness(base())
    print(
        f"default (pole placement, angle 10 Hz): step_15lb {today['step_15lb'][0]:.1f} s, chatter {cap:.1f} N·m "
        f"(the cap of every set); review: {t0n} / {n0} unstable plants of the tuning / default grid, "
        f"gain margin {g0:.2f}, "
        f"delay margin {d0:.3g} s\n"
    )
    head = (
        "| sensor set | q | qv | wind filter s | step_15lb settle s | chatter N·m | unstable grid plants | gm | dm s |"
    )
    print(head)
    print("|---|---|---|---|---|---|---|---|---|")
    fast: dict[str, tuple[float, Settings]] = {}
    robust: dict[str, tuple[float, Settings]] = {}
    for name, sens in SETS.items():
        for q in Q_GRID:
            for qv in QV_GRID:
                for wf in WF_GRID:
                    st = imu(sens, q, qv, wf)
                    t, _, ch = run(st, ("step_15lb",))["step_15lb"]
                    nt, n, g, dm = robustness(st)
                    print(
                        f"| {name} | {q:g} | {qv:g} | {wf:g} | {t:.1f} | {ch:.1f} | {nt} / {n} | {g:.2f} | {dm:.3g} |"
                    )
                    if ch > cap or not math.isfinite(t):
                        continue
                    if name not in fast or t < fast[name][0]:
                        fast[name] = (t, st)
                    # the criterion: every plant of the tuning grid stable
                    if nt == 0 and (name not in robust or t < robust[name][0]):
                        robust[name] = (t, st)
    for title, chosen in (
        ("fastest within the chatter cap (nominal plant only)", fast),
        ("every plant of the tuning grid (±10 %, ±1 sample) stable", robust),
    ):
        print(f"\n{title}:\n")
        print("| scenario | default settle / peak | " + " | ".join(chosen) + " |")
        print("|---|---|" + "---|" * len(chosen))
        results = {name: run(st, SCENARIOS) for name, (_, st) in chosen.items()}
        for sc in SCENARIOS:
            t0s, p0, _ = today[sc]
            cells = []
            for name in chosen:
                t, p, _ = results[name][sc]
                cells.append(f"{t:.1f} s ({(t / t0s - 1) * 100:+.0f} %) / {p * 100:.1f} cm")
            print(f"| {sc} | {t0s:.1f} s / {p0 * 100:.1f} cm | " + " | ".join(cells) + " |")
        for name, (_, st) in chosen.items():
            o = st.observer
            print(f"- {name}: q {o.Q[2]:g}, qv {o.Q[1]:g}, wind filter {o.wind_filter_tau_s:g} s")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


def square_gust() -> int:
    """``--square-gust``: why the angle-only Kalman (q = 300) 'settles' the square gust in 22.7 s: per-edge settles,
    bands and the last samples outside the band of the worst edge, beside the default's."""
    for label, s in (("default", base()), ("angle 10 Hz, kalman q 300", imu(SETS["angle 10 Hz"], 300.0))):
        r = run_compare(RollModel.nominal(), s, scenarios=["square_gust_15lb"], controllers=[CONTROLLER], workers=1)
        m, res = r.metrics[("square_gust_15lb", CONTROLLER)], r.runs[("square_gust_15lb", CONTROLLER)]
        worst = int(np.argmax(m.settling_per_edge_s))
        win = res.t >= res.edges[worst]
        if worst + 1 < len(res.edges):
            win &= res.t < res.edges[worst + 1]
        out = np.flatnonzero(np.abs(res.tip[win]) > m.band_m[worst])
        last = ", ".join(f"{res.t[win][i]:.1f} s {abs(res.tip[win][i]) * 1e3:.2f} mm" for i in out[-3:])
        print(
            f"{label}: per-edge settle {', '.join(f'{x:.1f}' for x in m.settling_per_edge_s)} s, band "
            f"{m.band_m[worst] * 1e3:.2f} mm, quiet RMS {m.quiet_rms_m * 1e3:.2f} mm; worst edge "
            f"{res.edges[worst]:.0f} s, last outside: {last}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(square_gust() if "--square-gust" in sys.argv[1:] else main())
