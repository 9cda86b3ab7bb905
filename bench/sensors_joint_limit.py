"""The joint causal limit: can ONE linear controller settle every scenario within r × its own limit?

``python bench/sensors_joint_limit.py [--scenarios A,B,...] [--replay] [--out CSV]`` (issue 21's criterion).
Each per-scenario causal limit (docs/limit.md, ``bench/sensors_limits.py``) is that scenario's own best LTI
controller; one design must serve them all. This finds

    r* = the least r such that one Q (chatter ≤ the cap, the same κ, taps, band and τmax bound as the
    per-scenario limits) settles every scenario i within r × limit_i,

by bisection on r: for each r one SOCP of :class:`cwstab.limit.causal.CausalProblem`, its target the first
scenario named (by default the cosine gust) at the offset ⌈r·limit/Ts⌉, every other scenario a bound at
r·limit_i (its bands from there on). Feasibility is monotone in r. The sensor set is
"angle + rate @ IMU rate" of :func:`cwstab.limit.named_sets` (the default config: IMU at 100 Hz, the PX4 gyro),
the limits :data:`bench_sensors_criteria.LIMITS` (measured at the default MPC's chatter 22.6 N·m, κ = 3,
200 / 20 taps). One line per SOCP: r, feasible, seconds; then r* and each scenario's settle of the Q found
(its SOCP settle: the first sample from which |mean tip| + κ·tip noise RMS stays in the band). ``--replay``:
that Q run with noise (seeds 0–2, the command clipped to ±τmax) as ``bench/bench_causal_sensors.py`` does, with
diagnostics (the same unclipped, the share of clipped samples, the noise-free run's metrics.py settle).
``--at R``: one SOCP at r = R. ``--lo R``: an r known infeasible (a subset's: fewer constraints, never a larger r*).
``--hold R``: not uniform — every other scenario held at R × its limit, the target's least settle (bisection on
its offset in one problem). ``--save FILE``: the Q found (scaled taps, numpy .npy).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.limit import named_sets
from cwstab.limit.causal import DEFAULT_FAST_TAPS, DEFAULT_NOISE_MARGIN, CausalProblem
from cwstab.limit.lifting import Channel, ExactSampler, channel_samples, responses
from cwstab.metrics import plant_settling, settling_times
from cwstab.model import RollModel
from cwstab.simulate.scenarios import Scenario, select_scenarios
from cwstab.validate import FloatArray

SET = "angle + rate @ IMU rate"
PAIR = ("cosine_gust", "step_15lb")
ALL = ("cosine_gust", "step_15lb", "step_25lb", "step_30lb", "square_gust_15lb", "wind_profile")
PEAK_FACTOR = 1.1
"""The per-scenario limits' peak cap (causal_limit's default)."""


@dataclass(frozen=True)
class JointSetup:
    """What every SOCP of one joint search shares (the per-scenario limits' own settings)."""

    model: RollModel
    settings: Settings
    items: tuple[tuple[Scenario, float], ...]
    """(scenario, its own causal limit s); the first is the SOCP's target."""
    cap_Nm: float
    channels: tuple[Channel, ...] | None
    n_taps: int = 200
    n_fast: int = DEFAULT_FAST_TAPS
    noise_margin: float = DEFAULT_NOISE_MARGIN


@dataclass(frozen=True, eq=False)
class JointStep:
    """One SOCP: ``r``, whether some Q meets it, its wall time (s), the Q's scaled taps (None: infeasible)."""

    r: float
    feasible: bool
    seconds: float
    problem: CausalProblem
    v: FloatArray | None


def samples(t_s: float, Ts: float) -> int:
    """A time as a sample offset, rounded up (the bounds' own rounding in CausalProblem)."""
    return math.ceil(t_s / Ts - 1e-9)


def joint_problem(setup: JointSetup, r: float) -> CausalProblem:
    """The SOCP of the target with every other scenario bounded at ``r`` × its own limit (built once per r)."""
    target = setup.items[0][0]
    bounds = [(sc, r * lim) for sc, lim in setup.items[1:]]
    return CausalProblem(
        setup.model,
        setup.settings,
        target,
        setup.cap_Nm,
        bounds,
        setup.n_taps,
        setup.noise_margin,
        PEAK_FACTOR,
        plant_settling(setup.model, setup.settings),
        setup.channels,
        setup.n_fast,
    )


def solve_at(setup: JointSetup, r: float) -> JointStep:
    """The joint SOCP at ``r``: the target within r·limit, every other scenario bounded at r·limit_i."""
    t0 = time.perf_counter()
    t_lim = setup.items[0][1]
    pb = joint_problem(setup, r)
    offset = min(samples(r * t_lim, pb.Ts), pb.max_offset)
    v = pb.feasible(offset)
    return JointStep(r, v is not None, time.perf_counter() - t0, pb, v)


def joint_bisect(
    setup: JointSetup,
    lo: float = 1.0,
    hi: float = 1.6,
    top: float = 1.7,
    tol: float = 0.02,
    report: Callable[[JointStep], None] | None = None,
    try_lo: bool = True,
) -> tuple[float, JointStep | None]:
    """The least feasible r on the grid of the bisection (r*, its step), or (inf, None) if ``top`` is infeasible.

    ``hi`` is tried first (the sanity point), then ``top`` if it fails; ``lo`` is assumed infeasible until the
    bisection comes within ``tol`` of it, then tried (r* = lo when it is feasible) unless ``try_lo`` is False
    (``lo`` known infeasible, e.g. from a subset of the scenarios: fewer constraints, never a larger r*).
    """
    steps: list[JointStep] = []

    def run(r: float) -> JointStep:
        s = solve_at(setup, r)
        steps.append(s)
        if report is not None:
            report(s)
        return s

    first_lo = lo
    best = run(hi)
    if not best.feasible:
        if top <= hi:
            return math.inf, None
        best = run(top)
        if not best.feasible:
            return math.inf, None
        lo, hi = hi, top
    while hi - lo > tol + 1e-12:
        mid = round((lo + hi) / 2, 6)
        s = run(mid)
        if s.feasible:
            hi, best = mid, s
        else:
            lo = mid
    if try_lo and lo == first_lo:
        s = run(lo)
        if s.feasible:
            hi, best = lo, s
    return hi, best


def target_given(
    setup: JointSetup, r_hold: float, hi_s: float, report: Callable[[float, bool, float], None] | None = None
) -> tuple[float, CausalProblem, FloatArray | None]:
    """The target's least settle (s; inf: none up to ``hi_s``) with every other scenario held at r_hold × its
    limit: one problem, bisection on the target's offset between its own limit (less a sample) and ``hi_s``."""
    t_lim = setup.items[0][1]
    pb = joint_problem(setup, r_hold)

    def run(k: int) -> FloatArray | None:
        t0 = time.perf_counter()
        v = pb.feasible(k)
        if report is not None:
            report(k * pb.Ts, v is not None, time.perf_counter() - t0)
        return v

    lo, hi = samples(t_lim, pb.Ts) - 1, min(samples(hi_s, pb.Ts), pb.max_offset)
    best = run(hi)
    if best is None:
        return math.inf, pb, None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        v = run(mid)
        if v is None:
            lo = mid
        else:
            hi, best = mid, v
    return hi * pb.Ts, pb, best


def lifted_taps(pb: CausalProblem, v: FloatArray) -> FloatArray:
    """The Q's taps per lifted channel, ``(channels, n_taps)``, N·m per rad or per rad/s."""
    q = v * pb.qs
    return q[None, :] if pb.mc is None else pb.mc.lifted(q)


def socp_settles(pb: CausalProblem, v: FloatArray) -> list[float]:
    """Per scenario of the problem (target first): the worst edge's first time (s after the edge) from which
    |mean tip| + κ·tip noise RMS stays in the SOCP's band."""
    q = v * pb.qs
    if pb.mc is None:
        tipn = pb.sigma * pb.arm * float(np.linalg.norm(np.convolve(pb.h, q)[: pb.h.size]))
    else:
        tipn = pb.arm * float(np.linalg.norm(pb.mc.tip_noise @ q))
    out = [0.0] * len(pb.data)
    for w in pb.windows:
        c_tip, A_tip = pb.data[w.scenario][0], pb.data[w.scenario][1]
        a = np.abs(c_tip[w.k0 : w.k1] + A_tip[w.k0 : w.k1] @ v) + pb.kappa * tipn
        out_ = np.flatnonzero(a > w.band)
        k = int(out_[-1]) + 1 if out_.size else 0
        out[w.scenario] = max(out[w.scenario], k * pb.Ts)
    return out


def replay(
    setup: JointSetup, pb: CausalProblem, v: FloatArray, seeds: int = 3, clip: bool = True
) -> list[tuple[float, float, float, float]]:
    """Per scenario: the worst settle (s, metrics.py) over noise seeds 0…seeds−1 of the Q run with noise
    (bench/bench_causal_sensors.py's replay: each lifted channel its own white noise, the command clipped to
    ±τmax unless ``clip`` is False), the noise-free command's peak |u|/τmax, the largest fraction of samples
    clipped in a noisy run and the noise-free run's settle (s, metrics.py: the band of its own peak)."""
    model, settings = setup.model, setup.settings
    Ts, arm, tmax = settings.mpc.Ts, settings.wing.arm_m, settings.wing.tau_max_Nm
    spec = plant_settling(model, settings)
    sig0 = math.radians(settings.noise.imu_sigma_deg)
    if setup.channels is None:
        chans = [("angle", 0.0, sig0)]
    else:
        chans = [(c.kind, o, c.sigma) for c in setup.channels for o in c.offsets(Ts)]
    q = lifted_taps(pb, v)
    sampler = ExactSampler(model, settings)
    out = []
    for sc, _ in setup.items:
        n = round(sc.duration_s / Ts) + 1
        t = np.arange(n, dtype=np.float64) * Ts
        d = responses(model, settings, sc, n)
        h = responses(model, settings, None, n)
        dc = [
            d if (k == "angle" and o == 0.0) else channel_samples(sampler, settings, k, o, sc, n) for k, o, _ in chans
        ]
        u0 = sum(np.convolve(qc, dcc)[:n] for qc, dcc in zip(q, dc, strict=True))
        worst = clipped = 0.0
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            u = np.zeros(n)
            for qc, dcc, (_, _, sig) in zip(q, dc, chans, strict=True):
                u += np.convolve(qc, dcc + sig * rng.standard_normal(n))[:n]
            clipped = max(clipped, float(np.mean(np.abs(u) > tmax)))
            if clip:
                u = np.clip(u, -tmax, tmax)
            tip = arm * (d + np.convolve(h, u)[:n])
            times, _ = settling_times(t, tip, sc.edges(), sig0 * arm, spec)
            worst = max(worst, max(times))
        tip0 = arm * (d + np.convolve(h, np.clip(u0, -tmax, tmax))[:n])
        mean = max(settling_times(t, tip0, sc.edges(), sig0 * arm, spec)[0])
        out.append((worst, float(np.max(np.abs(u0))) / tmax, clipped, mean))
    return out


def main() -> None:
    from bench_sensors_criteria import LIMITS

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", default=",".join(PAIR), help="comma-separated, the target first (or 'all')")
    ap.add_argument("--cap", type=float, default=22.6)
    ap.add_argument("--kappa", type=float, default=DEFAULT_NOISE_MARGIN)
    ap.add_argument("--fast-taps", type=int, default=DEFAULT_FAST_TAPS)
    ap.add_argument("--hi", type=float, default=1.6)
    ap.add_argument("--lo", type=float, default=None, help="an r known infeasible (e.g. a subset's last infeasible)")
    ap.add_argument("--at", type=float, default=None, help="one SOCP at this r only")
    ap.add_argument("--hold", type=float, default=None, help="others held at HOLD × limit: the target's settle")
    ap.add_argument("--replay", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--save", type=Path, default=None, help="the Q found (scaled taps, .npy)")
    a = ap.parse_args()
    names = list(ALL) if a.scenarios == "all" else a.scenarios.split(",")
    settings, model = Settings(), RollModel.nominal()
    (chosen,) = [s for s in named_sets(settings) if s.name == SET]
    scen = select_scenarios(settings, names, model=model)
    items = tuple((sc, LIMITS[sc.name][1]) for sc in scen)
    setup = JointSetup(model, settings, items, a.cap, chosen.channels, n_fast=a.fast_taps, noise_margin=a.kappa)
    label = "+".join(names)

    def report(s: JointStep) -> None:
        line = f"{label},{a.cap:g},{a.kappa:g},{a.fast_taps},{s.r:.4f},{s.feasible},{s.seconds:.0f}"
        if s.v is not None:
            line += "," + " ".join(f"{x:.1f}" for x in socp_settles(s.problem, s.v))
        print(line, flush=True)
        if a.out is not None:
            with a.out.open("a") as f:
                f.write(line + "\n")

    if a.hold is not None:

        def said(t: float, ok: bool, sec: float) -> None:
            print(f"{label},hold {a.hold:g},target settle {t:.1f} s,{ok},{sec:.0f}", flush=True)

        t_s, pb, v = target_given(setup, a.hold, a.hi * items[0][1], said)
        print(f"{items[0][0].name} with the others at {a.hold:g}× their limits: {t_s:.1f} s = {t_s / items[0][1]:.2f}×")
        if v is not None:
            print("SOCP settles (target first): " + " ".join(f"{x:.1f}" for x in socp_settles(pb, v)))
        return
    print("scenarios,cap_Nm,kappa,fast_taps,r,feasible,seconds,socp_settles_s (target first)", flush=True)
    if a.at is not None:
        step = solve_at(setup, a.at)
        report(step)
        r_star, best = (a.at, step) if step.feasible else (math.inf, None)
    else:
        lo = 1.0 if a.lo is None else a.lo
        r_star, best = joint_bisect(setup, lo=lo, hi=a.hi, report=report, try_lo=a.lo is None)
    print(f"r* = {r_star:.3f} ({label})")
    if best is None or best.v is None:
        return
    if a.save is not None:
        np.save(a.save, best.v)
    settles = socp_settles(best.problem, best.v)
    nan = (math.nan, math.nan, math.nan, math.nan)
    reps = replay(setup, best.problem, best.v) if a.replay else [nan] * len(items)
    free = replay(setup, best.problem, best.v, clip=False) if a.replay else [nan] * len(items)
    print(
        "| scenario | own limit s | r*·limit s | the Q's SOCP settle s | noisy replay (seeds 0-2, worst) s | "
        "unclipped s | noise-free peak |u|/τmax | samples clipped | noise-free, metrics.py's band s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for (sc, lim), st, rp, fr in zip(items, settles, reps, free, strict=True):
        print(
            f"| {sc.name} | {lim:.1f} | {r_star * lim:.2f} | {st:.1f} | {rp[0]:.1f} | {fr[0]:.1f} | {rp[1]:.3f} | "
            f"{100 * rp[2]:.1f} % | {rp[3]:.1f} |"
        )
    print(f"chatter {best.problem.chatter(best.v * best.problem.qs):.1f} N·m")


if __name__ == "__main__":
    main()
