"""The causal (LTI) limit on the nominal wing (``make bench``): how fast any linear controller seeing the noisy IMU
can settle the cosine gust with the tuner's chatter cap, alone and while no other scenario gets slower.

Prints: the default design's Q (its noise-to-torque response) and its chatter against the tuner's Lyapunov
figure; how well the noise margin κ reproduces the default's measured settles from its noise-free response; the
single-scenario causal limits; the joint limit (the issue's dominance criterion for the class of LTI
controllers) at κ = 0 and at the calibrated κ; and that joint Q replayed in the simulator with noise.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np

from cwstab.config import Settings, TuneSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import SimulationError
from cwstab.limit.causal import causal_limit, noise_to_torque, responses
from cwstab.limit.youla import YoulaReplay
from cwstab.metrics import compute_metrics, settling_times
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import builtin_scenarios
from cwstab.tune.evaluate import Evaluator, chatter_rms

SCENARIOS = ("step_15lb", "square_gust_15lb", "wind_profile", "cosine_gust", "step_25lb", "step_30lb")
"""The six scenarios of the dominance criterion (``step_15lb_faults`` is ``step_15lb`` to a linear law)."""
KAPPAS = (0.0, 1.0, 1.5, 2.0)
N_TAPS = 200
SEEDS = 3


def main() -> None:
    """Print the tables (see the module docstring)."""
    settings = Settings()
    model = RollModel.nominal()
    scen = builtin_scenarios()
    Ts, arm = settings.mpc.Ts, settings.wing.arm_m
    sigma = math.radians(settings.noise.imu_sigma_deg)
    probe = dataclasses.replace(settings, safety=dataclasses.replace(settings.safety, stale_samples=0))
    design = design_estimation_mpc(model, settings)
    q_def = noise_to_torque(
        EstimationMPC(design_estimation_mpc(model, probe), None, name="mpc_unconstrained"), model, probe, 1200
    )
    lyap = chatter_rms(design, sigma)
    cap = 1.5 * lyap
    print(f"default Q: chatter σ‖q‖ = {sigma * np.linalg.norm(q_def):.3f} N·m, tuner's Lyapunov {lyap:.3f} N·m")
    h = responses(model, settings, None, 1200)

    tuned = dataclasses.replace(settings, tune=TuneSettings(scenarios=SCENARIOS, noise_seeds=SEEDS))
    ev = Evaluator(model, tuned).evaluate(tuned)
    print(
        f"default, worst over noise seeds 0-{SEEDS - 1}: " + ", ".join(f"{k} {v:.1f}" for k, v in ev.settle_s.items())
    )

    # κ calibration: the default's noise-free response judged with the band tightened by κ × its tip noise RMS
    tipn = sigma * arm * float(np.linalg.norm(np.convolve(h, q_def)[: h.size]))
    print(f"default tip noise RMS {1e3 * tipn:.2f} mm; its mean response's settle with the band less κ·RMS:")
    print(f"  {'scenario':<18}" + "".join(f"  κ={k:<4g}" for k in KAPPAS) + "  measured")
    for name in SCENARIOS:
        sc = scen[name]
        n = round(sc.duration_s / Ts) + 1
        d = responses(model, settings, sc, n)
        tip = arm * (d + np.convolve(np.convolve(h[:n], q_def[:n])[:n], d)[:n])
        t = np.arange(n, dtype=float) * Ts
        cells = []
        bands = settling_times(t, tip, sc.edges(), sigma * arm)[1]
        edges = [*sc.edges(), sc.duration_s]
        for k in KAPPAS:
            worst = 0.0
            for te, tn, b in zip(edges[:-1], edges[1:], bands, strict=True):
                w = np.abs(tip[(t >= te - 1e-9) & (t < tn - 1e-9)])
                out = np.flatnonzero(w > b - k * tipn)
                worst = max(worst, (out[-1] + 1) * Ts if out.size else 0.0)
            cells.append(f"  {worst:>6.1f}")
        print(f"  {name:<18}" + "".join(cells) + f"  {ev.settle_s[name]:>8.1f}")

    def replay(q: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
        """Worst settle over the noise seeds of Q run as a controller through the simulator, s."""
        ctl = YoulaReplay(q, h, Ts, settings.wing.tau_max_Nm)
        out: dict[str, float] = {}
        for name in names:
            for i in range(SEEDS):
                noise = dataclasses.replace(settings.noise, seed=settings.noise.seed + i)
                s_i = dataclasses.replace(settings, noise=noise)
                met = compute_metrics(simulate(ctl, make_plant(model, s_i, Ts), scen[name], s_i))
                out[name] = max(out.get(name, 0.0), met.settling_time_s)
        return out

    print(f"causal limit of each scenario alone, chatter ≤ {cap:.1f} N·m (1.5× the default's), {N_TAPS} taps")
    print("(κ = 3: and its Q replayed with noise seeds 0-2, worst; the default's measured worst):")
    for name in SCENARIOS:
        t0 = time.perf_counter()
        r0 = causal_limit(model, settings, scen[name], cap, n_taps=N_TAPS, noise_margin=0.0)
        r3 = causal_limit(model, settings, scen[name], cap, n_taps=N_TAPS, noise_margin=3.0)
        again = replay(r3.q, (name,))[name] if r3.q.size else math.inf
        took = time.perf_counter() - t0
        print(
            f"  {name:<18} κ=0 {r0.settling_time_s:>4.1f} s   κ=3 {r3.settling_time_s:>4.1f} s, replayed {again:>5.1f} "
            f"s (chatter {r3.chatter_Nm:4.1f} N·m)   default {ev.settle_s[name]:.1f} s  [{took:.0f} s]"
        )

    others = [(scen[n], ev.settle_s[n]) for n in SCENARIOS if n != "cosine_gust"]
    target = 0.9 * ev.settle_s["cosine_gust"]
    print(
        f"joint: the least cosine-gust settle with the other five no slower than the default's "
        f"(criterion: ≤ {target:.2f} s), chatter ≤ {cap:.1f} N·m; each Q replayed with noise seeds 0-{SEEDS - 1}:"
    )
    last = None
    for k in (0.0, 1.5, 3.0):
        t0 = time.perf_counter()
        r = causal_limit(model, settings, scen["cosine_gust"], cap, bounds=others, n_taps=N_TAPS, noise_margin=k)
        verdict = "meets" if r.settling_time_s <= target + 1e-9 else "misses"
        print(
            f"  κ={k:g}: {r.settling_time_s:.1f} s ({verdict} the criterion); chatter {r.chatter_Nm:.1f} N·m, "
            f"tip noise {1e3 * r.tip_noise_rms_m:.2f} mm  [{time.perf_counter() - t0:.0f} s]"
        )
        if r.q.size:
            rep = replay(r.q, SCENARIOS)
            slower = [n for n in SCENARIOS if n != "cosine_gust" and rep[n] > ev.settle_s[n] + 1e-9]
            print(
                "    replayed: "
                + ", ".join(f"{n} {rep[n]:.1f}" for n in SCENARIOS)
                + f" s; slower than the default: {', '.join(slower) or 'none'}"
            )
            last = r
    # the SOCP knows the nominal plant only: the κ = 3 design on the corners of the ±10 % / ±30 % boxes
    if last is not None:
        ctl = YoulaReplay(last.q, h, Ts, settings.wing.tau_max_Nm)
        for f, dtd in ((0.1, 0.1), (0.3, 0.2)):
            st = []
            for fj, fk, fb, dt in itertools.product((1 - f, 1 + f), (1 - f, 1 + f), (1 - f, 1 + f), (-dtd, dtd)):
                mt = RollModel(J=model.J * fj, K=model.K * fk, B=model.B * fb, Td=model.delay + dt)
                try:
                    met = compute_metrics(simulate(ctl, make_plant(mt, settings, Ts), scen["step_15lb"], settings))
                    st.append(met.settling_time_s)
                except SimulationError:
                    st.append(math.inf)
            arr = np.array(st)
            ok = arr[np.isfinite(arr)]
            print(
                f"  κ=3 design, step_15lb on the 16 corners of ±{f:.0%} J, K, B and ±{dtd:g} s Td: "
                f"{ok.size}/16 settle, median {np.median(arr):.1f} s, "
                f"worst settled {ok.max() if ok.size else math.nan:.1f} s"
            )


if __name__ == "__main__":
    main()
