"""The causal limit of two sensor sets at the default MPC's chatter: the yardstick of issue 21's criteria.

``python bench/sensors_limits.py [--cap 22.6] [--out DIR] SCENARIO ...``: the sets "angle @ control rate"
(today) and "angle + rate @ IMU rate" (IMU 100 Hz, the PX4 gyro) of :func:`cwstab.limit.named_sets`, the very
SOCPs of ``cwstab limit --causal-chatter CAP --sensor-sets`` (the two other named sets skipped: they are not
needed by the criteria and double the time). One CSV row per (scenario, set) appended to
``DIR/limits_<scenario>.csv``. Run one scenario per process, at most two at a time (an IMU-rate SOCP is 10–60 s).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cwstab.config import Settings
from cwstab.limit import named_sets
from cwstab.limit.sensorsets import sensor_set_limits
from cwstab.model import RollModel
from cwstab.simulate.scenarios import select_scenarios

SETS = ("angle @ control rate", "angle + rate @ IMU rate")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--cap", type=float, default=22.6)
    ap.add_argument("--out", type=Path, default=Path("build/limits"))
    a = ap.parse_args()
    settings, model = Settings(), RollModel.nominal()
    sets = [s for s in named_sets(settings) if s.name in SETS]
    a.out.mkdir(parents=True, exist_ok=True)
    for sc in select_scenarios(settings, a.scenarios, model=model):
        t0 = time.time()
        path = a.out / f"limits_{sc.name}.csv"

        def report(r: object, path: Path = path, t0: float = t0) -> None:
            line = (
                f"{r.scenario},{r.sensor_set or SETS[0]},{a.cap:g},{r.settling_time_s:.3f},"  # type: ignore[attr-defined]
                f"{r.chatter_Nm:.3f},{r.tip_noise_rms_m:.6f},{time.time() - t0:.0f}"  # type: ignore[attr-defined]
            )
            print(line, flush=True)
            with path.open("a") as f:
                f.write(line + "\n")

        tab = sensor_set_limits(model, settings, [sc], sets, a.cap, progress=report)
        del tab


if __name__ == "__main__":
    main()
