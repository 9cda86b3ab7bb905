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
from cwstab.logs import RollLog, load_log
from cwstab.metrics import Metrics
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, simulate_log

MODELS = {
    "nominal": RollModel(6374.5, 25489.0, 3000.0, 1.0),
    "soft": RollModel(4000.0, 12000.0, 5000.0, 0.63),
    "stiff": RollModel(9000.0, 40000.0, 1500.0, 1.37),
}
EMPS = Path(__file__).resolve().parents[1] / "tests" / "data" / "emps"
LAGGED = RollModel(6374.5, 25489.0, 3000.0, 1.0, 0.05)


def _load() -> str:
    import os

    return f"{os.getloadavg()[0]:.1f}"


def _timed(log: RollLog) -> tuple[float, float]:
    """Median wall and CPU time of three identifications, s (CPU time is what a loaded machine does not inflate)."""
    wall, cpu = [], []
    for _ in range(3):
        w0, c0 = time.perf_counter(), time.process_time()
        identify([log])
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def timing() -> None:
    print("-- identification time per 120 s log at 100 Hz (median of 3; target < 2 s; load average " + _load() + ")")
    for kind in ("weight", "steps", "prbs", "mixed"):
        log = simulate_log(MODELS["nominal"], SimLogSettings(kind=kind, rate_hz=100.0, seed=1))
        wall, cpu = _timed(log)
        print(f"   {kind:7s} {log.n} samples: {wall:.2f} s wall, {cpu:.2f} s CPU")


def timing_khz() -> None:
    print(
        "-- identification time per 120 s log at 1 kHz and 2 kHz (steps, 3 mrad quantisation, 50 ms lag; median of 3)"
    )
    for rate in (1000.0, 2000.0):
        s = SimLogSettings(kind="steps", rate_hz=rate, quant_mrad=3.0, start_at_step=True, motor_Nm=800.0, seed=1)
        log = simulate_log(LAGGED, s)
        wall, cpu = _timed(log)
        print(f"   {rate:6.0f} Hz {log.n} samples: {wall:.2f} s wall, {cpu:.2f} s CPU (target < 2 s)")


def acceptance(n: int) -> None:
    print(
        f"-- log that starts at the step, 1 kHz, 3 mrad quantisation, 0.1 deg noise, Tm 50 ms, 800 N·m steps, "
        f"--initial auto; {n} seeds (targets: J, K 2 %, Td 10 ms, Tm 20 %)"
    )
    worst = {"J": 0.0, "K": 0.0, "B": 0.0, "Td": 0.0, "Tm": 0.0}
    kept = 0
    for seed in range(n):
        s = SimLogSettings(kind="steps", rate_hz=1000.0, quant_mrad=3.0, start_at_step=True, motor_Nm=800.0, seed=seed)
        res = identify([simulate_log(LAGGED, s, name="rig.csv")])
        m = res.model
        kept += int(res.identifiability["Tm"].startswith("identified"))
        e = {k: abs(getattr(m, k) / getattr(LAGGED, k) - 1) for k in ("J", "K", "B", "Tm")}
        e["Td"] = abs((m.Td if m.Td is not None else float("nan")) - 1.0)
        for k, v in e.items():
            worst[k] = max(worst[k], v)
        print(
            f"   seed {seed}: J {100 * e['J']:.2f} %  K {100 * e['K']:.2f} %  B {100 * e['B']:.2f} %  "
            f"Td {1000 * e['Td']:.1f} ms  Tm {1000 * m.Tm:.1f} ms ({100 * e['Tm']:.0f} %)  {res.elapsed_s:.2f} s"
        )
    print(
        f"   worst: J {100 * worst['J']:.2f} %, K {100 * worst['K']:.2f} %, B {100 * worst['B']:.2f} %, "
        f"Td {1000 * worst['Td']:.1f} ms, Tm {100 * worst['Tm']:.0f} %; Tm identified in {kept}/{n}"
    )


def lag_approximation() -> None:
    """Closed loop step_15lb: the design uses Td + Tm; the plant has the true lag, or the pure delay it stands for."""
    from cwstab.compare.run import run_compare
    from cwstab.config import Settings

    design = RollModel(6374.5, 25489.0, 3000.0, 1.05)
    plants = {"pure delay 1.05 s": design, "delay 1.0 s + lag 50 ms": LAGGED}
    print("-- design with Td_eff = Td + Tm = 1.05 s; step_15lb, plant with the true lag vs the pure delay")
    rows: dict[str, dict[str, Metrics]] = {}
    for name, pm in plants.items():
        r = run_compare(design, Settings(), scenarios=["step_15lb"], plant_model=pm, workers=1)
        for (_, c), mt in r.metrics.items():
            rows.setdefault(c, {})[name] = mt
    for c, by in rows.items():
        a, b = by["pure delay 1.05 s"], by["delay 1.0 s + lag 50 ms"]
        print(
            f"   {c:18s} settle {a.settling_time_s:.2f} -> {b.settling_time_s:.2f} s, IAE {a.iae_m_s:.4f} -> "
            f"{b.iae_m_s:.4f} m·s ({100 * (b.iae_m_s / a.iae_m_s - 1):+.1f} %), peak {100 * a.peak_tip_m:.2f} -> "
            f"{100 * b.peak_tip_m:.2f} cm"
        )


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
    ap.add_argument("--acceptance", type=int, default=10)
    args, _ = ap.parse_known_args()
    timing()
    timing_khz()
    acceptance(args.acceptance)
    lag_approximation()
    accuracy()
    coverage(args.coverage)
    boot_coverage(args.boot, 50)
    emps()


if __name__ == "__main__":
    main()
