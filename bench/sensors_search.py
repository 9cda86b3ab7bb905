"""Search a robust angle + gyro @ 100 Hz design for issue 21's criteria (selection over all six scenarios).

``python bench/sensors_search.py [--trials N] [--seed S] [--space broad|ramp|ramp_wide] [--objective all|steps]``:
optuna (TPE, seeded) over the IMU estimator's Kalman Q (q on τw; the rate's qv as the ratio q/qv, which is what
decides the tuning grid's stability; qθ on the angle), the R scale κ, the wind filter τ, the MPC's q_theta /
r_torque / Np and the disturbance structure (``broad``: constant or ramp; ``ramp``: the ramp model, with its qr and
rate τ, in the region the broad run found; ``ramp_wide``: wider MPC weights and the terminal weight too;
:data:`SPACES`). ``--out F``: the trials' file. ``--scan``: the tuning grid's stability over q, q/qv and the
wind filter only. One trial:

1. the design; every plant of the issue's tuning grid (J, K, B ±10 %, Td ±1 sample) stable, else rejected;
2. the constrained MPC (DAQP) on the nominal wing, scenario by scenario, hardest first (cosine gust, then the
   15 lb step, whose torque chatter — the torque's std over the last 15 s — must stay ≤ the default's); the
   trial stops as soon as its score exceeds the best complete trial's;
3. score (``--objective all``): a scenario above its issue target (0.85 × the default's settle on the step-like
   scenarios, 0.9 × on the cosine gust) scores 2 + settle / target (a violated hard requirement); otherwise
   settle / the criterion's bound (min(target, 1.15 × the causal limit of "angle + rate @ IMU rate"), or
   1.05 × the limit where the limit is above the target); the trial's score is the worst over the six
   scenarios. ``--objective steps``: the worst over the five step-like scenarios, the cosine gust's target kept
   as a hard requirement (its limit is out of reach of every design found: docs/control.md).

Limits: build/limits/limits_*.csv (``bench/sensors_limits.py``) where present, else :data:`PROVISIONAL`.

Each trial is one JSON line in ``--out`` (default build/search/trials.jsonl). Angle σ 0.1° per sample, the
PX4 gyro 0.0313 °/s per sample at 100 Hz (bench_sensors.py).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from bench_sensors import CONTROLLER, SCENARIOS, SETS, SIGMA, TUNING_FACTORS, TUNING_TD, base

from cwstab.compare.run import run_compare
from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.margins import robustness_grid
from cwstab.model import RollModel

PROVISIONAL = {
    "step_15lb": 1.9,
    "step_25lb": 2.1,
    "step_30lb": 2.2,
    "square_gust_15lb": 2.1,
    "wind_profile": 2.1,
    "cosine_gust": 4.6,
}
"""The limits at chatter 34 N·m (docs/limit.md; the square gust and wind profile guessed), until measured."""
IMU_SET = "angle + rate @ IMU rate"
_ANY = (0.0, 0.0, False)
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    # (low, high, log scale) per knob; "disturbance" is the categorical constant / ramp
    "broad": {
        "q": (1.0, 1e4, True),
        "ratio": (1e5, 1e10, True),
        "qth": (1e-10, 1e-4, True),
        "kappa": (0.3, 10.0, True),
        "wf": (0.0, 1.0, False),
        "q_theta": (0.3, 10.0, True),
        "r_torque": (0.3, 3.0, True),
        "Np": (15, 60, False),
        "disturbance": _ANY,
        "qr": (1e-2, 1e4, True),
        "rate_tau": (0.3, 10.0, True),
    },
    # where the broad run and a grid (docs/control.md) found the grid-stable, fast designs: the ramp model
    "ramp": {
        "q": (200.0, 5000.0, True),
        "ratio": (1e8, 2e9, True),
        "qth": (1e-10, 1e-6, True),
        "kappa": (0.3, 3.0, True),
        "wf": (0.15, 0.5, False),
        "q_theta": (0.5, 4.0, True),
        "r_torque": (0.5, 2.0, True),
        "Np": (20, 45, False),
        "qr": (10.0, 3000.0, True),
        "rate_tau": (1.0, 10.0, True),
    },
    # the ramp space with wider MPC weights, the terminal weight and a wider wind filter (for the steps)
    "ramp_wide": {
        "q": (200.0, 5000.0, True),
        "ratio": (1e8, 2e9, True),
        "qth": (1e-10, 1e-6, True),
        "kappa": (0.3, 3.0, True),
        "wf": (0.1, 0.6, False),
        "q_theta": (0.3, 10.0, True),
        "r_torque": (0.3, 3.0, True),
        "terminal_weight": (1.0, 200.0, True),
        "Np": (15, 60, False),
        "qr": (10.0, 3000.0, True),
        "rate_tau": (1.0, 10.0, True),
    },
}
ORDER = ("cosine_gust", "step_15lb", "step_30lb", "square_gust_15lb", "wind_profile", "step_25lb")
STEP_GAIN, COSINE_GAIN = 0.85, 0.90
LIMIT_FACTOR, OUT_FACTOR = 1.15, 1.05


def candidate(p: dict[str, Any]) -> Settings:
    """The IMU estimator (``sensors = "all"``, Kalman) on angle + gyro @ 100 Hz with the knobs ``p``."""
    s = base()
    ramp = p.get("disturbance", "ramp" if "qr" in p else "constant") == "ramp"
    Q = (p.get("qth", 0.0), p["qv"], p["q"]) + ((p["qr"],) if ramp else ())
    obs = replace(
        s.observer,
        method="kalman",
        sensors="all",
        R=p.get("kappa", 1.0) * SIGMA**2,
        Q=Q,
        wind_filter_tau_s=p["wf"],
        disturbance="ramp" if ramp else "constant",
        rate_tau_s=p.get("rate_tau", s.observer.rate_tau_s),
    )
    mpc = replace(s.mpc, q_theta=p.get("q_theta", 1.0), r_torque=p.get("r_torque", 1.0), Np=int(p.get("Np", s.mpc.Np)))
    return replace(s, observer=obs, mpc=mpc, sensors=SETS["angle+gyro 100 Hz"])


def grid_unstable(settings: Settings) -> tuple[int, float]:
    """(unstable plants of the tuning grid, worst spectral radius)."""
    d = design_estimation_mpc(RollModel.nominal(), settings)
    g = robustness_grid(d, TUNING_FACTORS, TUNING_TD)
    return g.n_unstable, g.worst_radius


def one(settings: Settings, name: str) -> tuple[float, float, float]:
    """Settle s, peak tip m, chatter N·m of the constrained MPC on ``name`` (nominal wing)."""
    r = run_compare(RollModel.nominal(), settings, scenarios=[name], controllers=[CONTROLLER], workers=1)
    m, res = r.metrics[(name, CONTROLLER)], r.runs[(name, CONTROLLER)]
    chatter = float(np.std(res.tau_cmd[res.t > res.t[-1] - 15.0]))
    t = m.settling_time_s if math.isfinite(m.settling_time_s) else 1000.0
    return t, m.peak_tip_m, chatter


def targets(today: dict[str, tuple[float, float, float]]) -> dict[str, float]:
    """The issue's target per scenario, s."""
    return {sc: (COSINE_GAIN if sc == "cosine_gust" else STEP_GAIN) * today[sc][0] for sc in SCENARIOS}


def limits(folder: Path) -> dict[str, float]:
    """The measured limits of :data:`IMU_SET` per scenario (s), :data:`PROVISIONAL` where none is."""
    out = dict(PROVISIONAL)
    for f in folder.glob("limits_*.csv"):
        for line in f.read_text().splitlines():
            parts = line.split(",")
            if len(parts) >= 4 and parts[1] == IMU_SET:
                out[parts[0]] = float(parts[3])
    return out


def score(sc: str, t: float, target: float, limit: float) -> float:
    """The scenario's score (module docstring)."""
    if t > target + 1e-9:
        return 2.0 + t / target
    bound = OUT_FACTOR * limit if limit > target else min(target, LIMIT_FACTOR * limit)
    return t / bound


def stability_scan() -> None:
    """``--scan``: unstable plants of the tuning grid over q, the ratio q/qv and the wind filter (constant model,
    the other knobs at their defaults): what makes the gyro's filter fragile and what makes it robust."""
    ratios = (3e7, 1e8, 3e8, 1e9, 1e10)
    print("| q (N·m)² | wind filter s | " + " | ".join(f"q/qv {r:g}" for r in ratios) + " |")
    print("|---|---|" + "---|" * len(ratios))
    for q in (300.0, 1000.0, 3000.0):
        for wf in (0.0, 0.15, 0.3, 1.0):
            cells = [str(grid_unstable(candidate({"q": q, "qv": q / r, "wf": wf}))[0]) for r in ratios]
            print(f"| {q:g} | {wf:g} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    import optuna

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("build/search/trials.jsonl"))
    ap.add_argument("--space", choices=sorted(SPACES), default="ramp", help="the search space (SPACES)")
    ap.add_argument(
        "--objective",
        choices=("all", "steps"),
        default="all",
        help="all: the worst score over the six; steps: over the step-like five, the cosine gust's target a constraint",
    )
    ap.add_argument("--scan", action="store_true", help="only the tuning grid's stability over q, q/qv, wind filter")
    a = ap.parse_args()
    if a.scan:
        stability_scan()
        return
    a.out.parent.mkdir(parents=True, exist_ok=True)
    today = {sc: one(base(), sc) for sc in SCENARIOS}
    tgt = targets(today)
    cap = today["step_15lb"][2]
    print("default", {k: round(v[0], 2) for k, v in today.items()}, f"chatter {cap:.2f}", flush=True)
    lim = limits(Path("build/limits"))
    print("limits", lim, flush=True)
    best = [math.inf]

    def objective(trial: optuna.Trial) -> float:
        space = SPACES[a.space]
        p: dict[str, Any] = {}
        for k, (lo, hi, log) in space.items():
            if k == "disturbance":
                p[k] = trial.suggest_categorical(k, ["constant", "ramp"])
            elif k == "Np":
                p[k] = trial.suggest_int(k, int(lo), int(hi))
            elif k in ("qr", "rate_tau") and p.get("disturbance", "ramp") != "ramp":
                continue
            else:
                p[k] = trial.suggest_float(k, lo, hi, log=log)
        p["qv"] = p["q"] / p["ratio"]
        t0 = time.time()
        rec: dict[str, Any] = {"trial": trial.number, "p": p}
        try:
            st = candidate(p)
            n_un, rad = grid_unstable(st)
        except Exception as e:
            rec["error"] = str(e)[:200]
            n_un, rad = -1, math.nan
        rec.update(n_unstable=n_un, radius=rad)
        worst = 10.0 + max(n_un, 1) / 81.0 if n_un != 0 else 0.0
        if n_un == 0:
            res: dict[str, list[float]] = {}
            for sc in ORDER:
                t, pk, ch = one(st, sc)
                res[sc] = [t, pk, ch]
                sc_score = score(sc, t, tgt[sc], lim[sc])
                if a.objective == "steps" and sc == "cosine_gust" and sc_score < 2.0:
                    sc_score = 0.0  # its target met: the score is the step-like scenarios' alone
                worst = max(worst, sc_score)
                if sc == "step_15lb" and ch > cap:
                    worst = max(worst, 5.0 + ch / cap)
                if worst > best[0]:
                    break
            rec["runs"] = res
            if len(res) == len(ORDER) and worst < best[0]:
                best[0] = worst
        rec.update(worst=worst, complete=len(rec.get("runs", {})) == len(ORDER), s=round(time.time() - t0, 1))
        with a.out.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        print(json.dumps(rec), flush=True)
        return worst

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=a.seed, n_startup_trials=12))
    # starting points: q 300 with the rate noise that keeps the grid stable at wind filter 0 / 0.3 s
    for q, ratio, wf in ((1000, 3e8, 0.3), (300, 3e8, 0.3)):
        study.enqueue_trial(
            {"q": q, "ratio": ratio, "qth": 1e-10, "kappa": 1, "wf": wf, "q_theta": 1, "r_torque": 1, "Np": 30}
            | ({"disturbance": "constant"} if "disturbance" in SPACES[a.space] else {})
            | ({"qr": 100.0, "rate_tau": 3.0} if a.space.startswith("ramp") else {})
            | ({"terminal_weight": 20.0} if a.space == "ramp_wide" else {})
        )
    if a.space.startswith("ramp"):  # the best of the first ramp run (examples/gyro_100hz.toml's values)
        study.enqueue_trial(
            {"q": 1190, "ratio": 4.2e8, "qth": 1.07e-8, "kappa": 0.694, "wf": 0.238, "q_theta": 0.934}
            | {"r_torque": 1.84, "Np": 26, "qr": 44.0, "rate_tau": 2.65}
            | ({"terminal_weight": 20.0} if a.space == "ramp_wide" else {})
        )
    study.optimize(objective, n_trials=a.trials)
    print("best", study.best_value, study.best_params, flush=True)


if __name__ == "__main__":
    main()
