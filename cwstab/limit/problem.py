"""One edge's LPs: the tip displacement affine in the commands, the minimax LP, the settling bisection, the polish.

:func:`edge_problem` takes ``tip = free + G du`` at the window's samples from
:class:`~cwstab.simulate.plant.SimplePlant` (exact ZOH, fractional delay, midpoint-sampled disturbance);
:class:`MinimaxLP` is the weighted ``min max |tip|`` LP built once per edge as a parametrised cvxpy problem (DPP);
:func:`least_settle_index` bisects on the first settled sample; :func:`polish` picks, among the commands that
settle there, the calmest. The method is stated in :mod:`cwstab.limit`; :mod:`cwstab.limit.oracle` runs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.errors import ConfigError, SolverError
from cwstab.model import RollModel
from cwstab.simulate.plant import ImuNoise, SimplePlant, delay_split
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray

POLISH_DU_WEIGHT = 0.05
"""Weight of the command changes in the polishing LP of the least-settling trajectory (per τmax, against cm)."""
SHRINK = 1.0 - 1e-6
"""The LP's band is this fraction of the metric's band (solver tolerance must not decide a sample)."""


@dataclass(frozen=True, eq=False)
class EdgeProblem:
    """Response data of one edge at the window's samples: ``tip = free + G du`` (m)."""

    t: FloatArray
    free: FloatArray
    G: FloatArray
    lo: FloatArray
    hi: FloatArray
    hold: float
    cols: np.ndarray
    """Window index of the sample each ``du`` entry is commanded at (may be past the window: none are)."""
    unaffected: int
    """Leading window samples no admissible command can move."""
    base_cmd: FloatArray
    """Commanded torque at the window's samples with ``du = 0`` (hold, then the feed-forward tail), N·m."""


def edge_problem(
    model: RollModel,
    settings: Settings,
    scenario: Scenario,
    t_e: float,
    t_next: float,
    reaction_s: float,
    horizon_s: float,
) -> EdgeProblem:
    """``tip = free + G du`` on the window ``[t_e, t_next)`` from the equilibrium before the edge (s, N·m, m)."""
    Ts, arm, tmax = settings.mpc.Ts, settings.wing.arm_m, settings.wing.tau_max_Nm
    k0 = math.floor(t_e / Ts + 1e-9)
    k_end = math.ceil(t_next / Ts - 1e-9) - 1  # last sample inside [t_e, t_next)
    n = k_end - k0 + 1
    t0 = k0 * Ts
    prev = float(scenario.tau_w(np.array([t_e - 1e-9]), settings)[0]) if t_e > 0 else 0.0
    if abs(prev) > tmax:
        raise ConfigError(
            f"scenario {scenario.name!r}: the disturbance before the edge at {t_e:g} s ({prev:.4g} N·m) "
            f"exceeds ±τmax = {tmax:g} N·m; no equilibrium to start the edge from"
        )

    def dist(tt: FloatArray) -> FloatArray:  # increment over the pre-edge equilibrium, local time
        ta = np.asarray(tt, dtype=float) + t0
        return np.asarray(np.where(ta < t_e, 0.0, scenario.tau_w(ta, settings) - prev), dtype=float)

    plant = SimplePlant(model, Ts, 1e12, ImuNoise(0.0, 0), settings.sim.substeps)
    plant.reset(dist, n)
    free = np.empty(n)
    for j in range(n):
        free[j] = plant.theta
        plant.advance(0.0)
    plant.reset(lambda tt: np.zeros_like(tt), n)
    imp = np.empty(n)
    for j in range(n):
        imp[j] = plant.theta
        plant.advance(1.0 if j == 0 else 0.0)
    t = np.asarray(t0 + np.arange(n) * Ts, dtype=float)
    i0 = int(np.count_nonzero(t < t_e - 1e-9))  # local samples before the edge (0 or 1)
    allowed = np.flatnonzero(t >= t_e + reaction_s - 1e-9)
    first = int(allowed[0]) if allowed.size else n
    kd, _ = delay_split(model.delay, Ts)
    lag = kd + 1  # a command at sample i first moves θ at sample i + kd + 1 (a fractional delay too)
    last = min(n - lag, first + max(1, round(horizon_s / Ts)))
    cols = np.arange(first, max(first, last))
    rows = np.arange(n)[:, None] - cols[None, :]
    G = np.where(rows >= 0, imp[np.clip(rows, 0, None)], 0.0)
    # after the horizon the commands cancel the known disturbance as it reaches the wing (clipped)
    tail = np.arange(max(first, last), max(first, n - lag))
    base = np.full(n, -prev)
    if tail.size:
        ff = np.clip(-dist(np.asarray(tail * Ts + model.delay, dtype=float)), -tmax + prev, tmax + prev)
        trow = np.arange(n)[:, None] - tail[None, :]
        free = free + np.where(trow >= 0, imp[np.clip(trow, 0, None)], 0.0) @ ff
        base[tail] += ff
    return EdgeProblem(
        t=t[i0:],
        free=free[i0:] * arm,
        G=G[i0:] * arm,
        lo=np.full(cols.size, -tmax + prev),
        hi=np.full(cols.size, tmax + prev),
        hold=prev,
        cols=cols - i0,
        unaffected=int(min(max(first + kd - i0 + 1, 0), n - i0)),
        base_cmd=base[i0:],
    )


MAX_TORQUE_AUTHORITY = 1e3
"""Largest ratio of the tip one sample of the command unit moves to the larger of the free response and
1 mm: the LPs' command unit is τmax up to it (the default wing: 0.2), less beyond (a τmax of 1e20 N·m
on the nominal wing would put coefficients of 1e16 next to ones of 1 in the LP, which HiGHS then
calls infeasible)."""


def lp_scale(p: EdgeProblem) -> float:
    """The LPs' command unit, N·m: τmax (the largest |bound|), capped by :data:`MAX_TORQUE_AUTHORITY`."""
    scale = max(float(np.max(np.abs(np.r_[p.lo, p.hi]))), 1.0) if p.G.shape[1] else 1.0
    g = float(np.max(np.abs(p.G))) if p.G.size else 0.0
    if g > 0.0:
        ref = max(float(np.max(np.abs(p.free))) if p.free.size else 0.0, 1e-3)
        scale = min(scale, max(MAX_TORQUE_AUTHORITY * ref / g, 1.0))
    return scale


MAX_SCALED_BOUND = 1e6
"""Bounds of the scaled commands beyond ±this are cut to it: at :data:`MAX_TORQUE_AUTHORITY` per unit
no LP needs them, and HiGHS solves a bound of 1e12 only inaccurately."""


def scaled_bounds(p: EdgeProblem, scale: float) -> tuple[FloatArray, FloatArray]:
    """The commands' bounds in units of ``scale`` (see :data:`MAX_SCALED_BOUND`)."""
    return (
        np.maximum(p.lo / scale, -MAX_SCALED_BOUND),
        np.minimum(p.hi / scale, MAX_SCALED_BOUND),
    )


class MinimaxLP:
    """``min s  s.t. |w ∘ (free + G du)| <= s``, bounds on du, optionally ``sign·tip_j >= level``.

    Solved scaled (du in units of τmax, tip in cm) with HiGHS through scipy (cvxpy's ``SCIPY`` solver:
    the LP's vertex solution, and no banner on stdout), Clarabel as the fallback.
    """

    TIP_UNIT = 0.01

    def __init__(self, p: EdgeProblem, *, floor: tuple[int, float, float] | None = None) -> None:
        import cvxpy as cp

        m = p.t.size
        self.nu = p.G.shape[1]
        self.scale = lp_scale(p)
        self.w = cp.Parameter(m, nonneg=True)
        self.v = cp.Variable(self.nu) if self.nu else None
        self.s = cp.Variable()
        tip = p.free / self.TIP_UNIT
        if self.v is not None:
            tip = tip + (p.G * (self.scale / self.TIP_UNIT)) @ self.v
        cons = [cp.multiply(self.w, tip) <= self.s, -cp.multiply(self.w, tip) <= self.s]
        if self.v is not None:
            lo, hi = scaled_bounds(p, self.scale)
            cons += [self.v >= lo, self.v <= hi]
            if floor is not None:
                j, sign, level = floor
                cons.append(sign * tip[j] >= level / self.TIP_UNIT)
        self.prob = cp.Problem(cp.Minimize(self.s), cons)
        if not self.prob.is_dpp():  # pragma: no cover - the construction above is DPP
            raise SolverError("limit: the LP is not DPP")
        self.p = p

    def solve(self, weights: FloatArray) -> tuple[float, FloatArray] | None:
        """(optimal max |tip| in m over the weighted samples, du in N·m), or None when infeasible."""
        import cvxpy as cp

        self.w.value = weights
        for solver, opts in (("SCIPY", {"scipy_options": {"method": "highs"}}), ("CLARABEL", {})):
            try:
                self.prob.solve(solver=solver, **opts)
            except cp.error.SolverError:
                continue
            if self.prob.status in ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate"):
                break
        status = self.prob.status
        if status in ("infeasible", "infeasible_inaccurate"):
            return None
        if status not in ("optimal", "optimal_inaccurate") or self.s.value is None:
            raise SolverError(f"limit: the LP solver ended with status {status!r}")
        if self.v is None:
            return float(self.s.value) * self.TIP_UNIT, np.zeros(0)
        du = np.clip(np.asarray(self.v.value, dtype=float) * self.scale, self.p.lo, self.p.hi)
        return float(self.s.value) * self.TIP_UNIT, du


def least_settle_index(lp: MinimaxLP, band: float, dwell_ok: int) -> tuple[int, FloatArray] | None:
    """Smallest window index k with max_{j>=k} |tip_j| <= band (and the commands), None if none."""
    m = lp.p.t.size

    def test(k: int) -> FloatArray | None:
        w = np.zeros(m)
        w[k:] = 1.0
        res = lp.solve(w)
        if res is None or res[0] > band * SHRINK:
            return None
        return res[1]

    best = test(dwell_ok)
    if best is None:
        return None
    lo, hi = -1, dwell_ok  # test(lo) fails (or lo = -1), test(hi) holds
    while hi - lo > 1:
        mid = (lo + hi) // 2
        du = test(mid)
        if du is None:
            lo = mid
        else:
            hi, best = mid, du
    return hi, best


def polish(p: EdgeProblem, k: int, band: float, floor: tuple[int, float, float] | None, du: FloatArray) -> FloatArray:
    """Among the commands settling at ``k``, the one with the least ∑|tip| (cm) after it plus
    :data:`POLISH_DU_WEIGHT` × ∑|Δu| (τmax) (a minimax solution rides the band's edges); ``du`` when that LP
    fails. The settling time stays ``k``: no command settles earlier."""
    import cvxpy as cp

    if p.G.shape[1] == 0:
        return du
    scale = lp_scale(p)
    unit = MinimaxLP.TIP_UNIT
    v = cp.Variable(p.G.shape[1])
    a = cp.Variable(p.t.size - k)  # a >= |tip| on the settled tail
    tail = p.free[k:] / unit + (p.G[k:] * (scale / unit)) @ v
    lim = band * SHRINK / unit
    lo, hi = scaled_bounds(p, scale)
    cons = [tail <= a, -tail <= a, a <= lim, v >= lo, v <= hi]
    if floor is not None:
        cons.append(floor[1] * (p.free[floor[0]] / unit + (p.G[floor[0]] * (scale / unit)) @ v) >= floor[2] / unit)
    d = cp.Variable(max(p.G.shape[1] - 1, 0))  # d >= |Δu|: a small price on command changes (no zig-zag)
    if d.size:
        cons += [cp.diff(v) <= d, -cp.diff(v) <= d]
    prob = cp.Problem(cp.Minimize(cp.sum(a) + POLISH_DU_WEIGHT * cp.sum(d)), cons)
    try:
        prob.solve(solver="SCIPY", scipy_options={"method": "highs"})
    except cp.error.SolverError:
        return du
    if prob.status != "optimal" or v.value is None:
        return du
    return np.clip(np.asarray(v.value, dtype=np.float64) * scale, p.lo, p.hi)


def window_commands(p: EdgeProblem, du: FloatArray) -> FloatArray:
    """The commanded torque at the window's samples (the hold before the reaction), N·m."""
    out = p.base_cmd.copy()
    keep = (p.cols >= 0) & (p.cols < p.t.size)
    out[p.cols[keep]] += du[keep]
    return out
