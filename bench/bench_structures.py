"""Which estimator structure moves the worst-case settling time? (issue 12, item 4; part of ``make bench``).

Four structures, each searched by the same seeded multivariate TPE (optuna, in memory) for TRIALS trials per seed
over the MPC weights, the horizon, the wind filter and the observer poles, minimising the worst settling
time over the six built-in scenarios on the nominal wing (the configured IMU noise and seed), under the
constraints of ``cwstab tune``'s dominance test: every plant of the tuning grid stable (±10 % J, K, B,
±1 sample Td, 5 points per axis), torque chatter at most 1.5× the default's, and no scenario slower than
the default (the ensemble constraint is left out here; ``bench_tune.py`` checks it):

* ``constant`` — the paper's observer on (θ, θ', τw) (three poles);
* ``ramp`` — the ramp wind model, ``[observer] disturbance = "ramp"`` (four poles, rate persistence);
* ``gust`` — a PROTOTYPE, not a cwstab feature: a mean wind plus a damped-oscillator gust,
  x_a = (θ, θ', τw, g, ġ) with τw = c + g, c constant and (g, ġ) a second-order mode of searched period
  and damping (a Dryden-like coloured gust over the mean wind); five poles; the MPC predicts the mode;
* ``triggered`` — a PROTOTYPE, not a cwstab feature: the constant-model observer with a second, fast gain
  blended in while an innovation detector fires (an EWMA of the innovation beyond k σ of its noise-only
  spread; the blend decays with a time constant after the last firing). Its chatter is the slow gain's
  (checked afterwards: noise-only runs with the detector free to fire); both gains' loops must be stable on the grid.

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
SEEDS = (1, 2)
"""Each structure is searched with each of these sampler seeds (TPE's result depends on it: one seed found the
triggered structure's 7.3 s, the other stopped at 7.5 s); the best over the seeds is printed."""
QUIET_S = 600.0
"""Length of the noise-only runs that measure the triggered prototype's real chatter and false firings, s."""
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
    _ramp_wind()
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
        fast = tuple(trial.suggest_float(f"fast_{i}", 0.05, 0.8) for i in (1, 2, 3))
        lam = trial.suggest_float("lam", 0.03, 0.5, log=True)
        k_sigma = trial.suggest_float("k_sigma", 2.0, 6.0)
        decay = math.exp(-s.mpc.Ts / trial.suggest_float("decay_s", 0.3, 8.0, log=True))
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

    def gust(trial: optuna.Trial) -> tuple[dict[str, float], float, float]:
        s = _suggest(trial, settings, False)
        poles = (*s.observer.poles, *(complex(trial.suggest_float(f"pole_{i}", 0.3, 0.97)) for i in (4, 5)))
        period = trial.suggest_float("gust_period_s", 2.0, 40.0, log=True)
        zeta = trial.suggest_float("gust_damping", 0.05, 1.5, log=True)
        try:
            d, gx = _gust_design(design_estimation_mpc(model, s), 2 * math.pi / period, zeta, poles)
        except CwstabError:
            return {}, math.inf, math.inf
        radius, chatter = _gust_radius_and_chatter(d, gx, ev.grid, sigma)
        if not math.isfinite(chatter):
            return {}, math.inf, radius
        ctrl = _GustMPC(d, gx)
        settle = {}
        for sc in scen:
            ctrl.reset()
            settle[sc.name] = compute_metrics(simulate(ctrl, make_plant(model, s, d.Ts), sc, s)).settling_time_s
        return settle, chatter, radius

    for name, fn in (
        ("constant", lambda t: linear(t, False)),
        ("ramp", lambda t: linear(t, True)),
        ("gust", gust),
        ("triggered", triggered),
    ):
        t0 = time.perf_counter()
        rows: list[tuple[float, float, float, dict[str, Any]]] = []

        def objective(trial: optuna.Trial, fn: Any = fn, rows: list[Any] = rows) -> float:
            settle, chatter, radius = fn(trial)
            worst = max((min(v, 1000.0) for v in settle.values()), default=1000.0)
            slower = max((min(settle[k], 1000.0) - default.settle_s[k] for k in settle), default=1000.0)
            cons = (radius - 1.0, chatter - cap, slower)
            for cname, value in zip(("grid", "chatter", "slower"), cons, strict=True):
                trial.set_constraint(cname, value)
            if all(c <= 1e-9 for c in cons):
                rows.append((worst, chatter, min(settle["cosine_gust"], 1000.0), dict(trial.params)))
            return worst

        for seed in SEEDS:
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=12)
            study = optuna.create_study(sampler=sampler)
            study.enqueue_trial(_default_params(settings, name))
            study.optimize(objective, n_trials=TRIALS)
        dt = time.perf_counter() - t0
        if not rows:
            print(f"{name:<10} no feasible trial ({dt:.0f} s)")
            continue
        best = min(rows, key=lambda r: (r[0], r[1]))
        n = TRIALS * len(SEEDS)
        print(
            f"{name:<10} feasible {len(rows):>3}/{n}: best worst-case settle {best[0]:.3g} s "
            f"({100 * (1 - best[0] / default.worst_settle_s):+.1f} %), chatter {best[1]:.3g} N·m "
            f"({best[1] / default.chatter_Nm:.2f}×), cosine gust {best[2]:.3g} s  [{dt:.0f} s]"
        )
        if name == "triggered":
            _quiet_check(model, settings, best[3], sigma)
            _found_triggered(model, settings, ev, default, sigma)


FOUND_TRIGGERED = {
    "pole_1": 0.8814320818761913, "pole_2": 0.822888434423259, "pole_3": 0.729448447922856,
    "wind_filter_tau_s": 0.3313112969918578, "q_theta": 0.1146576040602935, "r_torque": 0.5682651043637714,
    "terminal_weight": 7.8731715450100825, "Np": 11,
    "fast_1": 0.2674733545945168, "fast_2": 0.6475173065262317, "fast_3": 0.19548318435928982,
    "lam": 0.07000828261911016, "k_sigma": 2.49942913964191, "decay_s": 3.21244327471898,
}  # fmt: skip
"""The best triggered design found: a 300-trial TPE (seed 2, 20 start-up trials) warm-started at the fastest
cosine-gust design of an unconstrained search (fast poles 0.176, 0.633, 0.393, q_theta 0.597, r_torque 5.34,
terminal weight 15.6, Np 40: the gust in 7.1 s at 107 N·m of chatter); re-measured here. Exact values: rounded
to three digits the same design settles the gust in 7.4 s, not 7.3 s (the settling time jumps by the sample)."""


def _found_triggered(model: RollModel, settings: Settings, ev: Evaluator, default: Any, sigma: float) -> None:
    """Re-measure :data:`FOUND_TRIGGERED`: every scenario, both gains on the grid, chatter with the detector on."""
    p = FOUND_TRIGGERED
    s, d, fast = _triggered_design(model, settings, p)
    radius = max(float(grid_radii(d, ev.grid).max()), float(grid_radii(_with_gain(d, fast), ev.grid).max()))
    ctrl = EstimationMPC(d, None)
    ctrl.estimator = _TriggeredObserver(
        d.estimator, fast.L, p["lam"], p["k_sigma"], math.exp(-d.Ts / p["decay_s"]), sigma
    )
    settle = {}
    for sc in ev.scenarios:
        ctrl.reset()
        settle[sc.name] = compute_metrics(simulate(ctrl, make_plant(model, s, d.Ts), sc, s)).settling_time_s
    worst = max(settle.values())
    slower = [k for k, v in settle.items() if v > default.settle_s[k] + 1e-9]
    print(
        f"  triggered, the best design found (FOUND_TRIGGERED): worst settle {worst:.3g} s "
        f"({100 * (1 - worst / default.worst_settle_s):+.1f} %; "
        + ", ".join(f"{k} {v:.3g}" for k, v in settle.items())
        + f"), slower than the default: {slower or 'none'}, grid radius (both gains) {radius:.4f}"
    )
    # the search scored one noise realisation; the same design and the default on seeds 0–3, worst per scenario
    d0 = design_estimation_mpc(model, settings)
    worst_t: dict[str, float] = {}
    worst_d: dict[str, float] = {}
    for seed in range(4):
        s_i = dataclasses.replace(s, noise=dataclasses.replace(s.noise, seed=seed))
        b_i = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, seed=seed))
        for sc in ev.scenarios:
            ctrl.reset()
            t_i = compute_metrics(simulate(ctrl, make_plant(model, s_i, d.Ts), sc, s_i)).settling_time_s
            d_i = compute_metrics(
                simulate(EstimationMPC(d0, None), make_plant(model, b_i, d0.Ts), sc, b_i)
            ).settling_time_s
            worst_t[sc.name] = max(worst_t.get(sc.name, 0.0), t_i)
            worst_d[sc.name] = max(worst_d.get(sc.name, 0.0), d_i)
    print(
        "  the same over noise seeds 0–3 (worst per scenario), triggered vs default: "
        + ", ".join(f"{k} {worst_t[k]:.3g}/{worst_d[k]:.3g}" for k in worst_t)
        + f" s; slower than the default: {[k for k in worst_t if worst_t[k] > worst_d[k] + 1e-9] or 'none'}"
    )
    _quiet_check(model, settings, p, sigma)


def _triggered_design(
    model: RollModel, settings: Settings, p: dict[str, Any]
) -> tuple[Settings, EstimationMPCDesign, ObserverDesign]:
    """The triggered prototype's settings, its (slow-gain) design and the fast gain, from a trial's parameters."""
    obs = dataclasses.replace(
        settings.observer,
        poles=tuple(complex(p[f"pole_{i}"]) for i in (1, 2, 3)),
        wind_filter_tau_s=p["wind_filter_tau_s"],
    )
    mpc = dataclasses.replace(
        settings.mpc,
        q_theta=p["q_theta"],
        r_torque=p["r_torque"],
        terminal_weight=p["terminal_weight"],
        Np=int(p["Np"]),
    )
    s = dataclasses.replace(settings, observer=obs, mpc=mpc)
    d = design_estimation_mpc(model, s)
    return s, d, place_observer(d.aug, tuple(p[f"fast_{i}"] for i in (1, 2, 3)))


def _quiet_check(model: RollModel, settings: Settings, p: dict[str, Any], sigma: float) -> None:
    """The triggered prototype's chatter as it really is: noise-only runs, the detector free to fire."""
    from cwstab.simulate.scenarios import scenario_from_mapping

    s, d, obs_fast = _triggered_design(model, settings, p)
    L_fast = obs_fast.L
    quiet = scenario_from_mapping(
        "quiet", {"kind": "torque_steps", "duration_s": QUIET_S, "times_s": [0.0], "torques_Nm": [0.0]}
    )
    rms, on = [], []
    for seed in (0, 1, 2):
        s_i = dataclasses.replace(s, noise=dataclasses.replace(s.noise, seed=seed))
        est = _TriggeredObserver(d.estimator, L_fast, p["lam"], p["k_sigma"], math.exp(-d.Ts / p["decay_s"]), sigma)
        ctrl = EstimationMPC(d, None)
        ctrl.estimator = est
        weights: list[float] = []
        update = est.update

        def counted(tau: float, update: Any = update, est: Any = est, weights: list[float] = weights) -> None:
            update(tau)
            weights.append(est._w)

        est.update = counted  # type: ignore[method-assign]
        r = simulate(ctrl, make_plant(model, s_i, d.Ts), quiet, s_i)
        rms.append(float(np.sqrt(np.mean(r.tau_cmd[200:] ** 2))))
        on.append(float(np.mean(np.asarray(weights) > 0.5)))
    print(
        f"  triggered, best design, noise only ({QUIET_S:g} s x 3 seeds): torque RMS {min(rms):.3g}–{max(rms):.3g} N·m "
        f"(the slow gain's Lyapunov value {chatter_rms(d, sigma):.3g}); fast gain above half weight "
        f"{100 * max(on):.2g} % of the samples; params {', '.join(f'{k} {v:.3g}' for k, v in p.items())}"
    )


def _ramp_wind() -> None:
    """Where the ramp model pays: tracking a 0 → 10 km/h wind ramp over 20 s, and what it costs in chatter."""
    from cwstab.simulate.scenarios import scenario_from_mapping

    model, s = RollModel.nominal(), Settings()
    sc = scenario_from_mapping(
        "wind_ramp",
        {
            "kind": "wind_speed",
            "duration_s": 60.0,
            "times_s": [10.0, 30.0, 40.0],
            "speeds_kmh": [0.0, 10.0, 10.0],
            "interpolation": "linear",
        },
    )
    sigma = float(np.deg2rad(s.noise.imu_sigma_deg))
    for label, obs in (
        ("constant (default)", s.observer),
        (
            "ramp 0.7…0.85, 5 s",
            dataclasses.replace(s.observer, disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=5.0),
        ),
    ):
        ss = dataclasses.replace(s, observer=obs)
        d = design_estimation_mpc(model, ss)
        r = simulate(EstimationMPC(d, None), make_plant(model, ss, d.Ts), sc, ss)
        on = (r.t > 12.0) & (r.t < 30.0)
        rms = 1000 * float(np.sqrt(np.mean(r.tip[on] ** 2)))
        print(f"wind ramp, {label:<20}: tip RMS during the ramp {rms:.3g} mm, chatter {chatter_rms(d, sigma):.3g} N·m")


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
    if structure == "gust":
        p |= {"pole_4": 0.8, "pole_5": 0.7, "gust_period_s": 10.0, "gust_damping": 0.7}
    if structure == "triggered":
        p |= {"fast_1": 0.4, "fast_2": 0.45, "fast_3": 0.5, "lam": 0.1, "k_sigma": 4.0, "decay_s": 2.0}
    return p


def _gust_design(
    d: EstimationMPCDesign, w: float, zeta: float, poles: tuple[complex, ...]
) -> tuple[EstimationMPCDesign, np.ndarray]:
    """The gust prototype: the (θ, θ', τw, g, ġ) observer on the constant design, and the mode's prediction ``gx``.

    Returns the design (its ``mpc.gamma_rate`` is None: the prototype's controller and loop add ``gx · x̂[3:]``).
    """
    import scipy.linalg

    from cwstab.model import AugmentedModel

    dm, Ts = d.dm, d.dm.Ts
    Pg = scipy.linalg.expm(np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]]) * Ts)
    A = np.zeros((5, 5))
    A[:2, :2], A[:2, 2], A[2, 2] = dm.A, dm.Bw, 1.0
    A[2, 3], A[2, 4] = Pg[0, 0] - 1.0, Pg[0, 1]  # τw = c + g: τw⁺ − τw = g⁺ − g
    A[3:, 3:] = Pg
    z3 = np.zeros(3)
    aug = AugmentedModel(A, np.r_[dm.B0, z3], np.r_[dm.B1, z3], np.array([[1.0, 0.0, 0.0, 0.0, 0.0]]))
    obs = place_observer(aug, poles)
    # τw(k+j) − τw(k) = a (I + Pg + … + Pg^(j−1)) e(k), a = (Pg00 − 1, Pg01); outputs through the wind's Markov terms
    Az, _, Ez, Cz = dm.delay_chain()
    n_rows = dm.kd + d.mpc.Np
    CA = [Cz[0]]
    for _ in range(n_rows):
        CA.append(CA[-1] @ Az)
    markov_e = np.array([ca @ Ez for ca in CA[:-1]])
    a = np.array([Pg[0, 0] - 1.0, Pg[0, 1]])
    cs, S, P = [np.zeros(2)], np.zeros((2, 2)), np.eye(2)
    for _ in range(1, n_rows):
        S, P = S + P, P @ Pg
        cs.append(a @ S)
    c = np.array(cs)
    rows = np.arange(dm.kd + 1, dm.kd + d.mpc.Np + 1)
    gx = np.array([markov_e[:i][::-1] @ c[:i] for i in rows])
    return dataclasses.replace(d, aug=aug, observer=obs), gx


class _GustMPC(EstimationMPC):
    """The unconstrained MPC with the gust mode's predicted wind added to the free response."""

    def __init__(self, design: EstimationMPCDesign, gx: np.ndarray) -> None:
        super().__init__(design, None)
        self._gx = gx

    def free_response(self) -> np.ndarray:
        return np.asarray(super().free_response() + self._gx @ self.estimator.x_hat[3:], dtype=float)

    def law(self, y: float, accepted: bool) -> float:
        # the explicit law is computed in its state-feedback form (not from free_response): add k·gx x̂[3:]
        return super().law(y, accepted) + float(self.design.mpc.k_first @ (self._gx @ self.estimator.x_hat[3:]))


def _gust_loop(d: EstimationMPCDesign, gx: np.ndarray, plants: Any) -> Any:
    """The review loop of the gust prototype: the library's MPC realisation with ``k·gx`` on x̂[3:] in its output.

    Adding to the output row alone is the gust law exactly when the design delay is >= 1 sample (the observer
    does not read this sample's command), as on the nominal wing.
    """
    from cwstab.design.loop import closed_loop, mpc_realisation

    ctrl = mpc_realisation(d)
    C = ctrl.C.copy()
    C[0, 3:5] += d.mpc.k_first @ gx  # the states are (x̂ (5), τf): x̂[3:] are the gust states
    return closed_loop(dataclasses.replace(ctrl, C=C), plants)


def _gust_radius_and_chatter(d: EstimationMPCDesign, gx: np.ndarray, grid: Any, sigma: float) -> tuple[float, float]:
    import scipy.linalg

    from cwstab.design.loop import model_batch, plant_from_discrete, spectral_radii

    JJ, KK, BB, OO = np.meshgrid(grid.J, grid.K, grid.B, grid.dTd_s, indexing="ij")
    radius = float(spectral_radii(_gust_loop(d, gx, model_batch(d.model, d.Ts, J=JJ, K=KK, B=BB, dTd=OO)).A).max())
    loop = _gust_loop(d, gx, plant_from_discrete(d.dm))
    M0 = loop.A[0]
    if radius >= 1.0 or float(np.max(np.abs(np.linalg.eigvals(M0)))) >= 1.0:
        return radius, math.inf
    Nn = loop.B[0][:, loop.inputs.index("imu_noise")]
    r = loop.C[loop.outputs.index("tau_m")]
    P = scipy.linalg.solve_discrete_lyapunov(M0, np.outer(Nn, Nn) * sigma**2)
    return radius, math.sqrt(max(float(r @ P @ r), 0.0))


def _with_gain(d: EstimationMPCDesign, obs: ObserverDesign) -> EstimationMPCDesign:
    return dataclasses.replace(d, observer=obs)


if __name__ == "__main__":
    main()
