"""Which estimator structure moves the worst-case settling time? (issue 12, item 4; part of ``make bench``).

Three structures, each searched by the same seeded multivariate TPE (optuna, in memory) for TRIALS trials
over the MPC weights, the horizon, the wind filter and the observer poles, minimising the worst settling
time over the six built-in scenarios on the nominal wing (the configured IMU noise and seed), under the
constraints of ``cwstab tune``'s dominance test: every plant of the tuning grid stable (±10 % J, K, B,
±1 sample Td, 5 points per axis), torque chatter at most 1.5× the default's, and no scenario slower than
the default (the ensemble constraint is left out here; ``bench_tune.py`` checks it):

* ``constant`` — the paper's observer on (θ, θ', τw) (three poles);
* ``ramp`` — the ramp wind model, ``[observer] disturbance = "ramp"`` (four poles, rate persistence);
* ``triggered`` — a PROTOTYPE, not a cwstab feature: the constant-model observer with a second, fast gain
  blended in while an innovation detector fires (an EWMA of the innovation beyond k σ of its noise-only
  spread; the blend decays with a time constant after the last firing). Its chatter is the slow gain's
  (the detector idles on noise alone); both gains' loops must be stable on the grid.

Printed: per structure, the best worst-case settle among the feasible trials and its chatter, and the
best cosine-gust settle. The target of issue 12 is a worst case <= 0.9 × the default's.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Any

import numpy as np
import optuna

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import CwstabError
from cwstab.estimators.gains import ObserverDesign, place_observer
from cwstab.estimators.observer import DisturbanceObserver
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.tune.evaluate import Evaluator, chatter_rms, grid_radii

TRIALS = int(os.environ.get("CWSTAB_BENCH_STRUCTURE_TRIALS", "150"))
SCENARIOS = ("step_15lb", "square_gust_15lb", "wind_profile", "cosine_gust", "step_25lb", "step_30lb")


class _TriggeredObserver(DisturbanceObserver):
    """The prototype: slow gain L, fast gain Lf blended in by an innovation detector (see the module docstring)."""

    def __init__(self, design: Any, L_fast: np.ndarray, lam: float, k_sigma: float, decay: float, sigma: float):
        super().__init__(design)
        self._L_slow = self._L.copy()
        self._L_fast = L_fast
        self._lam = lam
        self._thr = k_sigma * sigma * math.sqrt(lam / (2.0 - lam))
        self._decay = decay
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._g = 0.0
        self._w = 0.0

    def update(self, tau: float) -> None:
        if self._accepted:
            self._g += self._lam * ((self._y - self._xh[0]) - self._g)
            self._w = 1.0 if abs(self._g) > self._thr else self._w * self._decay
        self._L = self._L_slow + self._w * (self._L_fast - self._L_slow)
        super().update(tau)


def main() -> None:
    """Search each structure, print the comparison."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    model = RollModel.nominal()
    base = Settings()
    settings = dataclasses.replace(base, tune=dataclasses.replace(base.tune, scenarios=SCENARIOS, ensemble_samples=0))
    ev = Evaluator(model, settings)
    default = ev.evaluate(settings)
    sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
    cap = settings.tune.chatter_factor * default.chatter_Nm
    print(
        f"default: worst settle {default.worst_settle_s:.3g} s (target <= {0.9 * default.worst_settle_s:.3g} s), "
        f"chatter {default.chatter_Nm:.3g} N·m (cap {cap:.3g}); {TRIALS} TPE trials per structure"
    )
    scen = ev.scenarios

    def linear(trial: optuna.Trial, ramp: bool) -> tuple[dict[str, float], float, float]:
        s = _suggest(trial, settings, ramp)
        e = ev.evaluate(s)
        return e.settle_s, e.chatter_Nm, e.grid_worst_radius

    def triggered(trial: optuna.Trial) -> tuple[dict[str, float], float, float]:
        s = _suggest(trial, settings, False)
        fast = tuple(trial.suggest_float(f"fast_{i}", 0.2, 0.8) for i in (1, 2, 3))
        lam = trial.suggest_float("lam", 0.05, 0.5, log=True)
        k_sigma = trial.suggest_float("k_sigma", 2.5, 6.0)
        decay = math.exp(-s.mpc.Ts / trial.suggest_float("decay_s", 0.3, 5.0, log=True))
        try:
            d = design_estimation_mpc(model, s)
            obs_fast = place_observer(d.aug, fast)
        except CwstabError:
            return {}, math.inf, math.inf
        radius = max(float(grid_radii(d, ev.grid).max()), float(grid_radii(_with_gain(d, obs_fast), ev.grid).max()))
        ctrl = EstimationMPC(d, None)
        ctrl.estimator = _TriggeredObserver(d.estimator, obs_fast.L, lam, k_sigma, decay, sigma)
        settle = {}
        for sc in scen:
            ctrl.reset()
            settle[sc.name] = compute_metrics(simulate(ctrl, make_plant(model, s, d.Ts), sc, s)).settling_time_s
        return settle, chatter_rms(d, sigma), radius

    for name, fn in (
        ("constant", lambda t: linear(t, False)),
        ("ramp", lambda t: linear(t, True)),
        ("triggered", triggered),
    ):
        t0 = time.perf_counter()
        rows: list[tuple[float, float, float]] = []

        def objective(trial: optuna.Trial, fn: Any = fn, rows: list[tuple[float, float, float]] = rows) -> float:
            settle, chatter, radius = fn(trial)
            worst = max((min(v, 1000.0) for v in settle.values()), default=1000.0)
            slower = max((min(settle[k], 1000.0) - default.settle_s[k] for k in settle), default=1000.0)
            cons = (radius - 1.0, chatter - cap, slower)
            for cname, value in zip(("grid", "chatter", "slower"), cons, strict=True):
                trial.set_constraint(cname, value)
            if all(c <= 1e-9 for c in cons):
                rows.append((worst, chatter, min(settle["cosine_gust"], 1000.0)))
            return worst

        sampler = optuna.samplers.TPESampler(seed=1, multivariate=True, n_startup_trials=12)
        study = optuna.create_study(sampler=sampler)
        study.enqueue_trial(_default_params(settings, name))
        study.optimize(objective, n_trials=TRIALS)
        dt = time.perf_counter() - t0
        if not rows:
            print(f"{name:<10} no feasible trial ({dt:.0f} s)")
            continue
        best = min(rows)
        print(
            f"{name:<10} feasible {len(rows):>3}/{TRIALS}: best worst-case settle {best[0]:.3g} s "
            f"({100 * (1 - best[0] / default.worst_settle_s):+.1f} %), chatter {best[1]:.3g} N·m "
            f"({best[1] / default.chatter_Nm:.2f}×), cosine gust {best[2]:.3g} s  [{dt:.0f} s]"
        )


def _suggest(trial: optuna.Trial, settings: Settings, ramp: bool) -> Settings:
    n = 4 if ramp else 3
    poles = tuple(complex(trial.suggest_float(f"pole_{i}", 0.3, 0.95)) for i in range(1, n + 1))
    obs = dataclasses.replace(
        settings.observer,
        disturbance="ramp" if ramp else "constant",
        poles=poles,
        wind_filter_tau_s=trial.suggest_float("wind_filter_tau_s", 0.0, 1.0),
        rate_tau_s=trial.suggest_float("rate_tau_s", 0.1, 10.0, log=True) if ramp else settings.observer.rate_tau_s,
    )
    mpc = dataclasses.replace(
        settings.mpc,
        q_theta=trial.suggest_float("q_theta", 0.01, 10.0, log=True),
        r_torque=trial.suggest_float("r_torque", 0.1, 30.0, log=True),
        terminal_weight=trial.suggest_float("terminal_weight", 1.0, 1000.0, log=True),
        Np=trial.suggest_int("Np", 5, 60),
    )
    return dataclasses.replace(settings, observer=obs, mpc=mpc)


def _default_params(settings: Settings, structure: str) -> dict[str, float]:
    """The default design as the first trial of each structure (the ramp: a fourth pole at 0.8, 1 s)."""
    p: dict[str, float] = {f"pole_{i}": float(complex(z).real) for i, z in enumerate(settings.observer.poles, 1)}
    p |= {"wind_filter_tau_s": settings.observer.wind_filter_tau_s, "q_theta": settings.mpc.q_theta}
    p |= {"r_torque": settings.mpc.r_torque, "terminal_weight": settings.mpc.terminal_weight}
    p["Np"] = settings.mpc.Np
    if structure == "ramp":
        p |= {"pole_4": 0.8, "rate_tau_s": 1.0}
    if structure == "triggered":
        p |= {"fast_1": 0.4, "fast_2": 0.45, "fast_3": 0.5, "lam": 0.1, "k_sigma": 4.0, "decay_s": 2.0}
    return p


def _with_gain(d: EstimationMPCDesign, obs: ObserverDesign) -> EstimationMPCDesign:
    return dataclasses.replace(d, observer=obs)


if __name__ == "__main__":
    main()
