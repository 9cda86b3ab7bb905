"""A budgeted ``cwstab tune`` run that tries to dominate the default design (``make bench``).

Budget: at most TRIALS finished trials or TIMEOUT_S seconds per worker, WORKERS local processes against one
SQLite storage; the six built-in scenarios; the tuning grid ±10 % in J, K, B and ±1 sample in Td (5 points per
axis, 625 plants); a 500-sample ensemble per trial; the chosen and the default re-checked on 2 000 samples.

"Dominates the default" (issue 12): no built-in scenario slower, the worst settling time over the six at least
10 % shorter, every plant of the grid stable, at most 0.5 % of the 2 000-sample ensemble not settling, torque
chatter at most 1.5× the default's. Printed: the verdict, the chosen design's ratio to the limit and its ±30 %
stress-grid result (the design review's grid).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

from cwstab.config import Settings
from cwstab.model import RollModel
from cwstab.tune.evaluate import Evaluator
from cwstab.tune.outputs import ratios, summarise, write_tune_dir
from cwstab.tune.study import TrialRecord, run_study

TRIALS = int(os.environ.get("CWSTAB_BENCH_TUNE_TRIALS", "240"))
DISTURBANCE = os.environ.get("CWSTAB_BENCH_TUNE_DISTURBANCE", "both")
NOISE_SEEDS = int(os.environ.get("CWSTAB_BENCH_TUNE_NOISE_SEEDS", "3"))
TIMEOUT_S = float(os.environ.get("CWSTAB_BENCH_TUNE_TIMEOUT_S", "360"))
WORKERS = 2
CHECK_SAMPLES = 2000
PROBE = 400


def main() -> None:
    """Run the study, print the default against the chosen design and the verdict."""
    import dataclasses

    base = Settings()
    # the wind model is part of the search: the paper's constant model and the ramp model (issue 12, item 4)
    # and each scenario is scored on NOISE_SEEDS noise realisations (the worst counts: no seed luck)
    settings = dataclasses.replace(
        base, tune=dataclasses.replace(base.tune, disturbance=DISTURBANCE, noise_seeds=NOISE_SEEDS)
    )
    model = RollModel.nominal()
    out = Path(os.environ.get("CWSTAB_BENCH_TUNE_OUT", "build/bench_tune"))
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        t0 = time.perf_counter()
        trials = run_study(url, "bench", model, settings, n_trials=TRIALS, timeout_s=TIMEOUT_S, workers=WORKERS)
        wall = time.perf_counter() - t0
        ev = Evaluator(model, settings)
        summary = summarise(trials, model, settings, ev, check_samples=CHECK_SAMPLES)
        write_tune_dir(summary, settings, out, [f"make bench (bench/bench_tune.py): {len(trials)} trials."])
    d, c = summary.default, summary.chosen
    assert d is not None
    print(
        f"budget: {TRIALS} trials or {TIMEOUT_S:g} s per worker, {WORKERS} workers; "
        f"ran {len(trials)} trials in {wall:.0f} s ({wall / max(len(trials), 1):.2f} s per trial per core pair)"
    )
    print(f"tuning grid: {summary.grid.describe()}")
    print(f"{'scenario':<18} {'limit s':>8} {'default s':>10} {'chosen s':>9}")
    slower = []
    for name, lim in summary.limits.items():
        sd = float(d.attrs["settle_s"][name])
        sc = float(c.attrs["settle_s"][name])
        if sc > sd + 1e-9:
            slower.append(name)
        print(f"{name:<18} {lim.settling_time_s:>8.3g} {sd:>10.3g} {sc:>9.3g}")
    worst_d, worst_c = d.values[0], c.values[0]
    print(f"worst settle: default {worst_d:.3g} s, chosen {worst_c:.3g} s ({100 * (1 - worst_c / worst_d):+.1f} %)")
    print(f"chatter: default {d.values[1]:.3g} N·m, chosen {c.values[1]:.3g} N·m ({c.values[1] / d.values[1]:.2f}×)")
    sr, pr = ratios(c.attrs, summary.limits)
    sr_d, pr_d = ratios(d.attrs, summary.limits)
    print(
        f"ratio to the limit (worst scenario): settle {sr:.2f}× (default {sr_d:.2f}×), "
        f"peak {pr:.2f}× (default {pr_d:.2f}×)"
    )
    print(
        f"tuning grid: chosen worst radius {c.attrs['grid_worst_radius']:.4f}, {c.attrs['grid_unstable']} unstable "
        f"of {summary.grid.n}"
    )
    ens_c, ens_d = summary.ensemble_check["chosen"], summary.ensemble_check["default"]
    print(
        f"ensemble ({CHECK_SAMPLES} samples, step_15lb): not settled chosen {100 * ens_c:.2f} %, "
        f"default {100 * ens_d:.2f} %"
    )
    st_c, st_d = summary.stress_unstable["chosen"], summary.stress_unstable["default"]
    print(f"±30 % stress grid: chosen {st_c[0]} of {st_c[1]} unstable, default {st_d[0]} of {st_d[1]}")
    checks = {
        "no scenario slower": not slower,
        "worst settle >= 10 % shorter": worst_c <= 0.9 * worst_d,
        "grid stable": int(c.attrs["grid_unstable"]) == 0,
        "ensemble <= 0.5 % not settled": ens_c <= 0.005,
        "chatter <= 1.5x default": c.values[1] <= 1.5 * d.values[1],
    }
    for k, v in checks.items():
        print(f"  {'ok  ' if v else 'FAIL'} {k}")
    found = all(checks.values()) and c.number != d.number
    print(f"dominating design found: {'YES' if found else 'NO'} (trial {c.number}; params {c.params})")
    print(f"outputs: {out}/ (pareto.csv, pareto.png, chosen.toml, tune.md)")
    _per_structure(trials, d.values)
    if not found:
        _structure_probe(model, settings, 0.9 * worst_d, d.values[1])
    if not math.isfinite(worst_c):  # pragma: no cover - a broken run
        sys.exit(1)


def _per_structure(trials: list[TrialRecord], default_values: tuple[float, ...]) -> None:
    """Per wind model: trials, feasible ones, the best worst-case settle among the feasible and its chatter."""
    groups: dict[str, list[TrialRecord]] = {}
    for t in trials:
        groups.setdefault(str(t.params.get("disturbance", "constant")), []).append(t)
    for name, ts in sorted(groups.items()):
        feas = [t for t in ts if t.feasible]
        if not feas:
            print(f"wind model {name}: {len(ts)} trials, none feasible")
            continue
        best = min(feas, key=lambda t: (t.values[0], t.values[1]))
        at_best = min(t.values[1] for t in feas if t.values[0] <= best.values[0] + 1e-9)
        print(
            f"wind model {name}: {len(ts)} trials, {len(feas)} feasible; best worst-case settle {best.values[0]:.3g} s "
            f"(default {default_values[0]:.3g} s), least chatter at it {at_best:.3g} N·m "
            f"({at_best / default_values[1]:.2f}× the default's)"
        )


def _structure_probe(model: RollModel, settings: Settings, target_s: float, chatter_d: float, n: int = PROBE) -> None:
    """Why not: random designs over the whole search space, scored on the scenario that sets the worst case."""
    import dataclasses

    import numpy as np

    from cwstab.tune.space import apply_params

    worst_sc = "cosine_gust"
    s1 = dataclasses.replace(
        settings, tune=dataclasses.replace(settings.tune, scenarios=(worst_sc,), ensemble_samples=0)
    )
    ev = Evaluator(model, s1)
    rng = np.random.default_rng(1)
    hits = []
    t = settings.tune
    for _ in range(n):
        p = {f"pole_{i}": float(rng.uniform(t.poles[0], t.poles[-1])) for i in (1, 2, 3)}
        p |= {
            "wind_filter_tau_s": float(rng.uniform(t.wind_filter_tau_s[0], t.wind_filter_tau_s[-1])),
            "q_theta": float(np.exp(rng.uniform(*np.log(t.q_theta)))),
            "r_torque": float(np.exp(rng.uniform(*np.log(t.r_torque)))),
            "terminal_weight": float(np.exp(rng.uniform(*np.log(t.terminal_weight)))),
            "Np": int(rng.integers(int(t.Np[0]), int(t.Np[1]) + 1)),
        }
        e = ev.evaluate(apply_params(s1, p))
        if e.worst_settle_s <= target_s + 1e-9 and e.grid_worst_radius < 1.0:
            hits.append(e.chatter_Nm)
    least = f"{min(hits):.3g} N·m ({min(hits) / chatter_d:.2f}× the default's)" if hits else "—"
    print(
        f"structure probe: {n} random designs over the search space on {worst_sc}: {len(hits)} settle it within "
        f"{target_s:.3g} s with the tuning grid stable; the least chatter among them {least}"
    )


if __name__ == "__main__":
    main()
