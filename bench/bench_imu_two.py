"""Two IMUs, one fault: isolation time, settle and the command around the isolation (docs/safety.md's table).

Run: ``.venv/bin/python bench/bench_imu_two.py``. Nominal wing, two IMUs each with angle (σ 0.1°) and gyro, the
IMU estimator (``[observer] sensors = "all"``, Kalman, R = σ², Q = (0, 0, 1e3)), both MPCs; the gyro at the PX4
logs' noise (0.0099 °/s per sample at 10 Hz, 0.0313 °/s at 100 Hz: √10 times). Per IMU rate, the fault-free
``step_15lb`` and the four scenarios of :data:`cwstab.simulate.scenarios.IMU_FAULT_TABLES` (each fault on imu1
from t = 11 s, in the transient of the 15 lb step at 10 s), 60 s each, the same noise in every run:

* ``settle``: the settling time and its ratio to the fault-free two-IMU run's;
* ``iso``: the delay from the fault's start to the isolation of imu1 (s), and ``back`` the re-admission time;
* ``dev``: max |τ − τ_fault-free| over ±0.5 s around the isolation, N·m (5 % τmax = 40 N·m);
* ``step``: the command's step change at the isolation's two samples beyond the fault-free run's, N·m (next to
  the fault-free run's own per-sample change after 20 s, printed with it).

``--false-alarms``: instead, the unconstrained MPC on every fault-free default scenario of the wing with noise
seeds 0, 1, 2 at each rate, and the isolations they count (none expected).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.factory import build_controllers
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import IMU_FAULT_TABLES, all_scenarios, known_scenarios

FAULT_AT = 11.0
SETS = ((None, 0.0099), (100.0, 0.0313))  # (rate_hz, gyro σ °/s per sample)


def settings(rate_hz: float | None, gyro: float) -> Settings:
    """The wing's settings with two identical angle + gyro IMUs and the IMU estimator."""
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=math.radians(0.1) ** 2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=("angle", "rate"), rate_hz=rate_hz, rate_sigma_deg_s=gyro)
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu, imu)))


def false_alarms() -> None:
    """Print the isolations of fault-free runs (the default scenarios, three seeds, both rates)."""
    model = RollModel.nominal()
    for rate_hz, gyro in SETS:
        total = runs = 0
        for seed in (0, 1, 2):
            s = settings(rate_hz, gyro)
            s = replace(s, noise=replace(s.noise, seed=seed))
            ctrl = build_controllers(model, s, ["mpc_unconstrained"])["mpc_unconstrained"]
            for sc in all_scenarios(s, model).values():
                if sc.sensor:
                    continue
                r = simulate(ctrl, make_plant(model, s, ctrl.Ts), sc, s)
                total += int(r.imu_isolations or 0)
                runs += 1
        print(f"{rate_hz or 10:g} Hz: {total} isolations in {runs} fault-free runs")


def main() -> None:
    """Print the table."""
    if "--false-alarms" in sys.argv:
        false_alarms()
        return
    model = RollModel.nominal()
    for rate_hz, gyro in SETS:
        s = settings(rate_hz, gyro)
        ctrls = build_controllers(model, s, ["mpc_unconstrained", "mpc_constrained"])
        known = known_scenarios(s, model)
        for cname, ctrl in ctrls.items():
            free = simulate(ctrl, make_plant(model, s, ctrl.Ts), known["step_15lb"], s)
            s_free = compute_metrics(free).settling_time_s
            du = np.abs(np.diff(free.tau_cmd))[free.t[1:] > 20.0]
            print(
                f"\n{rate_hz or 10:g} Hz, gyro {gyro} °/s, {cname}: fault-free settle {s_free:.2f} s, isolations "
                f"{free.imu_isolations}, its |Δτ| per sample after 20 s: median {np.median(du):.1f} N·m, "
                f"99th percentile {np.percentile(du, 99):.1f} N·m"
            )
            for name in IMU_FAULT_TABLES:
                r = simulate(ctrl, make_plant(model, s, ctrl.Ts), known[name], s)
                assert r.imu_isolated is not None
                st = compute_metrics(r).settling_time_s
                on = np.flatnonzero(r.imu_isolated != 0)
                line = f"  {name:22s} settle {st:5.2f} s ({st / s_free:4.2f}×)"
                if on.size:
                    k = int(on[0])
                    off = np.flatnonzero((r.imu_isolated == 0) & (np.arange(r.t.size) > k))
                    near = (r.t >= r.t[k] - 0.5) & (r.t <= r.t[k] + 0.5)
                    dev = float(np.abs(r.tau_cmd - free.tau_cmd)[near].max())
                    step = float(np.abs(np.diff(r.tau_cmd - free.tau_cmd))[k - 1 : k + 1].max())
                    back = f"{r.t[off[0]] - FAULT_AT:5.1f}" if off.size else "  -  "
                    line += (
                        f"  iso {r.t[k] - FAULT_AT:4.2f} s  back {back} s  dev {dev:5.1f} N·m  step {step:5.1f} N·m"
                        f"  isolations {r.imu_isolations} recoveries {r.imu_recoveries}"
                    )
                else:
                    line += "  never isolated"
                ok = np.all(np.isfinite(r.tau_cmd)) and np.abs(r.tau_cmd).max() <= r.tau_max
                print(line + ("" if ok else "  COMMAND OUT OF BOUNDS"))


if __name__ == "__main__":
    main()
