"""Identification benchmarks: time per log, accuracy sweep, 95 % interval coverage, real EMPS data.

Run: ``.venv/bin/python bench/bench_identify.py`` (or ``make bench``). ``--coverage N`` sets the
seeded repeats of the coverage study (default 100). Each section prints the numbers that
``docs/identify.md`` quotes.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cwstab.identify import IdentSettings, identify
from cwstab.logs import load_log
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log

MODELS = {
    "nominal": RollModel(6374.5, 25489.0, 3000.0, 1.0),
    "soft": RollModel(4000.0, 12000.0, 5000.0, 0.63),
    "stiff": RollModel(9000.0, 40000.0, 1500.0, 1.37),
}
EMPS = Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "emps"


def timing() -> None:
    print("-- identification time per 120 s log at 100 Hz (median of 3; target < 2 s)")
    for kind in ("weight", "steps", "prbs", "mixed"):
        log = simulate_log(MODELS["nominal"], SimLogSettings(kind=kind, rate_hz=100.0, seed=1))
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            identify([log])
            times.append(time.perf_counter() - t0)
        print(f"   {kind:7s} {log.n} samples: {statistics.median(times):.2f} s")


def accuracy() -> None:
    print("-- accuracy sweep, 0.1 deg IMU noise, 120 s logs: max |relative error| of J, K, B; |Td error|")
    worst = {"J": 0.0, "K": 0.0, "B": 0.0, "Td": 0.0}
    for name, m in MODELS.items():
        for rate in (20.0, 50.0, 100.0, 200.0):
            for kind in ("weight", "steps"):
                log = simulate_log(m, SimLogSettings(kind=kind, rate_hz=rate, seed=int(rate) + 7))
                got = identify([log]).model
                errs = {k: abs(getattr(got, k) / getattr(m, k) - 1) for k in ("J", "K", "B")}
                td = abs(got.Td - m.delay) if got.Td is not None else float("nan")
                if got.Td is not None:
                    worst["Td"] = max(worst["Td"], td)
                for k, v in errs.items():
                    worst[k] = max(worst[k], v)
                print(
                    f"   {name:7s} {rate:5.0f} Hz {kind:6s} J {100 * errs['J']:.2f} %  K {100 * errs['K']:.2f} %"
                    f"  B {100 * errs['B']:.2f} %  Td {1000 * td:.1f} ms"
                )
    print(
        f"   worst: J {100 * worst['J']:.2f} %, K {100 * worst['K']:.2f} %, B {100 * worst['B']:.2f} %, "
        f"Td {1000 * worst['Td']:.1f} ms (targets 2 %, 20 ms)"
    )


def coverage(n: int) -> None:
    m = MODELS["nominal"]
    print(f"-- 95 % interval coverage over {n} seeded repeats (nominal, mixed weight+PRBS, 120 s at 50 Hz)")
    hits = {"J": 0, "K": 0, "B": 0, "Td": 0}
    white = indep = 0
    for seed in range(n):
        log = simulate_log(m, SimLogSettings(kind="mixed", rate_hz=50.0, seed=1000 + seed))
        res = identify([log])
        white += int(res.fits[0].whiteness.passed)
        ind = res.fits[0].independence
        indep += int(ind is not None and ind.passed)
        for p in res.params:
            true = m.delay if p.name == "Td" else getattr(m, p.name)
            hits[p.name] += int(p.low <= true <= p.high)
    half = 1.96 * np.sqrt(0.95 * 0.05 / n)
    print("   " + ", ".join(f"{k} {100 * v / n:.0f} %" for k, v in hits.items()) + f" (±{100 * half:.0f} % sampling)")
    print(
        f"   residual tests passed (true model, 99 % level): whiteness {100 * white / n:.0f} %, "
        f"input independence {100 * indep / n:.0f} %"
    )


def boot_coverage(n: int, reps: int) -> None:
    m = MODELS["nominal"]
    print(
        f"-- bootstrap ({reps} replicates) interval (value ± 1.96 se*) coverage over {n} repeats (weight test, 50 Hz)"
    )
    hits = {"J": 0, "K": 0, "B": 0}
    for seed in range(n):
        log = simulate_log(m, SimLogSettings(kind="weight", rate_hz=50.0, seed=2000 + seed))
        res = identify([log], IdentSettings(bootstrap=reps, seed=seed))
        for p in res.params:
            lo, hi = p.boot_low or 0.0, p.boot_high or 0.0
            hits[p.name] += int(lo <= getattr(m, p.name) <= hi)
    print("   " + ", ".join(f"{k} {100 * v / n:.0f} %" for k, v in hits.items()))


def emps() -> None:
    if not (EMPS / "emps_main.csv").is_file():
        print(f"-- EMPS: skipped, {EMPS} not found")
        return
    main, pulses = load_log(EMPS / "emps_main.csv"), load_log(EMPS / "emps_pulses.csv")
    for coulomb in (True, False):
        s = IdentSettings(method="inverse-dynamics", coulomb=coulomb, stiffness=False)
        res = identify([main], s, validation=[pulses])
        extra = ", ".join(f"{p.name} {p.value:.3g} ± {p.stderr:.2g}" for p in res.extra)
        print(
            f"-- EMPS inverse dynamics, coulomb={coulomb}: M {res.model.J:.2f} kg (ref 95.1), "
            f"Fv {res.model.B:.1f} N·s/m (ref 203.5) {extra}; torque fit {res.fits[0].fit_pct:.1f} % "
            f"(estimation), {res.fits[1].fit_pct:.1f} % (emps_pulses validation); {res.elapsed_s:.2f} s"
        )


def main() -> None:
    """Run every section."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--coverage", type=int, default=100)
    ap.add_argument("--boot", type=int, default=20)
    args, _ = ap.parse_known_args()
    timing()
    accuracy()
    coverage(args.coverage)
    boot_coverage(args.boot, 50)
    emps()


if __name__ == "__main__":
    main()
