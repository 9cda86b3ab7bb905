"""The physical limit: the least settling time and the least peak any controller could reach.

An *oracle* knows the disturbance the moment it starts. Its torque is still piecewise constant at
the controller's sample time Ts, bounded by ±τmax, and waits out the plant's (possibly fractional)
input delay Td; with a *reaction time* t_r the command may change only at samples t_k >= t_e + t_r
after a disturbance edge t_e (0 = the oracle; Ts = the earliest a sampled controller that sees the
edge in its next measurement can act; more = a detection delay).

Per disturbance edge (the same windows as :mod:`cwstab.metrics`): the wing is at rest at the edge,
in the equilibrium of the disturbance just before it (θ = 0, torque cancelling it: the best any
controller can have left behind), and the window runs to the next edge or the end of the run.
The true tip displacement at the samples is affine in the commands,
``e = e_free + G Δu`` (both taken from the :class:`~cwstab.simulate.plant.SimplePlant` with its
exact ZOH, fractional delay and midpoint-sampled disturbance), so

* the least peak is the LP ``min P  s.t. |e_j| <= P`` on the window, ``|u| <= τmax``;
* the least settling time is the smallest sample index k_T for which the LP
  ``min s  s.t. |e_j| <= s (j >= k_T)`` reaches ``s <= b``, found by bisection on k_T (feasibility
  is monotone in k_T). ``b = max(band_frac·P, noise_factor·σ_tip, min_band)`` is the band of
  metrics.py, with P the peak any admissible trajectory must reach (the part of the free response
  the torque cannot yet affect); a second pass widens the band to the peak of the first solution
  and keeps that peak as a constraint, which can only shorten the time. The reported settling time
  and peak are computed by :func:`cwstab.metrics.settling_times` on the solution itself.

Every LP is built once per edge as a parametrised cvxpy problem (DPP) and solved with Clarabel.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.config import Settings
from cwstab.errors import ConfigError, SolverError
from cwstab.metrics import SettlingSpec, settling_times
from cwstab.model import RollModel
from cwstab.simulate.plant import ImuNoise, SimplePlant, delay_split
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray, check_scalar

LIMIT_COLUMNS = ("scenario", "reaction_s", "settling_time_s", "peak_tip_m")
"""Columns of ``limit.csv``, exactly."""
POLISH_DU_WEIGHT = 0.05
"""Weight of the command changes in the polishing LP of the least-settling trajectory (per τmax, against cm)."""
MIN_PEAK_FOR_RATIO_M = 0.01
"""A limit peak below this (a gust the oracle cancels) gives no peak ratio, m."""
_SHRINK = 1.0 - 1e-6
"""The LP's band is this fraction of the metric's band (solver tolerance must not decide a sample)."""


@dataclass(frozen=True, eq=False)
class EdgeLimit:
    """The limit after one disturbance edge.

    Attributes
    ----------
    edge_s : float
        Edge time, s.
    settling_time_s : float
        Least settling time after the edge, s (inf: no admissible torque settles it).
    peak_tip_m : float
        Least peak |tip displacement| over the window, m.
    band_m : float
        Settling band of the least-settling trajectory, m.
    t : array
        Sample times of the window, s.
    tip_settle, tip_peak : array
        Tip displacement of the least-settling and of the least-peak trajectory, m.
    tau_settle, tau_peak : array
        Their commanded torques at the window's samples, N·m.
    """

    edge_s: float
    settling_time_s: float
    peak_tip_m: float
    band_m: float
    t: FloatArray
    tip_settle: FloatArray
    tip_peak: FloatArray
    tau_settle: FloatArray
    tau_peak: FloatArray


@dataclass(frozen=True, eq=False)
class LimitResult:
    """The limit of one scenario at one reaction time (worst edge, as in metrics.csv)."""

    scenario: str
    reaction_s: float
    edges: tuple[EdgeLimit, ...]

    @property
    def settling_time_s(self) -> float:
        """Worst least settling time over the edges, s (NaN without an edge)."""
        return max((e.settling_time_s for e in self.edges), default=math.nan)

    @property
    def peak_tip_m(self) -> float:
        """Largest least peak over the edges, m (NaN without an edge)."""
        return max((e.peak_tip_m for e in self.edges), default=math.nan)

    def row(self) -> dict[str, str | float]:
        """The ``limit.csv`` row."""
        return {
            "scenario": self.scenario,
            "reaction_s": self.reaction_s,
            "settling_time_s": self.settling_time_s,
            "peak_tip_m": self.peak_tip_m,
        }


@dataclass(frozen=True, eq=False)
class _EdgeProblem:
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


def _edge_problem(
    model: RollModel,
    settings: Settings,
    scenario: Scenario,
    t_e: float,
    t_next: float,
    reaction_s: float,
    horizon_s: float,
) -> _EdgeProblem:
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
    return _EdgeProblem(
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


class _LP:
    """``min s  s.t. |w ∘ (free + G du)| <= s``, bounds on du, optionally ``sign·tip_j >= level``.

    Solved scaled (du in units of τmax, tip in cm) with HiGHS through scipy (cvxpy's ``SCIPY`` solver:
    the LP's vertex solution, and no banner on stdout), Clarabel as the fallback.
    """

    TIP_UNIT = 0.01

    def __init__(self, p: _EdgeProblem, *, floor: tuple[int, float, float] | None = None) -> None:
        import cvxpy as cp

        m = p.t.size
        self.nu = p.G.shape[1]
        self.scale = max(float(np.max(np.abs(np.r_[p.lo, p.hi]))), 1.0) if self.nu else 1.0
        self.w = cp.Parameter(m, nonneg=True)
        self.v = cp.Variable(self.nu) if self.nu else None
        self.s = cp.Variable()
        tip = p.free / self.TIP_UNIT
        if self.v is not None:
            tip = tip + (p.G * (self.scale / self.TIP_UNIT)) @ self.v
        cons = [cp.multiply(self.w, tip) <= self.s, -cp.multiply(self.w, tip) <= self.s]
        if self.v is not None:
            cons += [self.v >= p.lo / self.scale, self.v <= p.hi / self.scale]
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


def _least_settle_index(lp: _LP, band: float, dwell_ok: int) -> tuple[int, FloatArray] | None:
    """Smallest window index k with max_{j>=k} |tip_j| <= band (and the commands), None if none."""
    m = lp.p.t.size

    def test(k: int) -> FloatArray | None:
        w = np.zeros(m)
        w[k:] = 1.0
        res = lp.solve(w)
        if res is None or res[0] > band * _SHRINK:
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


def _polish(p: _EdgeProblem, k: int, band: float, floor: tuple[int, float, float] | None, du: FloatArray) -> FloatArray:
    """Among the commands settling at ``k``, the one with the least ∑|tip| (cm) after it plus
    :data:`POLISH_DU_WEIGHT` × ∑|Δu| (τmax) (a minimax solution rides the band's edges); ``du`` when that LP
    fails. The settling time stays ``k``: no command settles earlier."""
    import cvxpy as cp

    if p.G.shape[1] == 0:
        return du
    scale = max(float(np.max(np.abs(np.r_[p.lo, p.hi]))), 1.0)
    unit = _LP.TIP_UNIT
    v = cp.Variable(p.G.shape[1])
    a = cp.Variable(p.t.size - k)  # a >= |tip| on the settled tail
    tail = p.free[k:] / unit + (p.G[k:] * (scale / unit)) @ v
    lim = band * _SHRINK / unit
    cons = [tail <= a, -tail <= a, a <= lim, v >= p.lo / scale, v <= p.hi / scale]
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
    return np.clip(np.asarray(v.value, dtype=float) * scale, p.lo, p.hi)


def edge_limit(
    model: RollModel,
    settings: Settings,
    scenario: Scenario,
    t_e: float,
    t_next: float,
    reaction_s: float,
    spec: SettlingSpec | None = None,
    horizon_s: float = 10.0,
) -> EdgeLimit:
    """The least settling time and least peak after the edge at ``t_e`` (window up to ``t_next``), s."""
    spec = spec or SettlingSpec()
    p = _edge_problem(model, settings, scenario, t_e, t_next, reaction_s, horizon_s)
    sigma_tip = float(np.deg2rad(settings.noise.imu_sigma_deg)) * settings.wing.arm_m
    m = p.t.size
    tip_of = (lambda du: p.free + p.G @ du) if p.G.shape[1] else (lambda du: p.free.copy())
    # least peak
    peak_lp = _LP(p)
    res = peak_lp.solve(np.ones(m))
    assert res is not None  # always feasible
    du_peak = res[1]
    tip_peak = tip_of(du_peak)
    # least settle: band from the peak no admissible torque can avoid, then widened to the solution's peak
    p_free = float(np.max(np.abs(p.free[: max(p.unaffected, 1)])))

    def band_for(peak: float) -> float:
        return max(spec.band_frac * peak, spec.noise_factor * sigma_tip, spec.min_band_m)

    dwell_ok = int(np.flatnonzero(p.t[-1] - p.t >= spec.min_dwell_s - 1e-9)[-1]) if m else 0
    found = _least_settle_index(peak_lp, band_for(p_free), dwell_ok)
    du_settle = found[1] if found is not None else du_peak
    if found is not None:
        used: tuple[int, float, tuple[int, float, float] | None] = (found[0], band_for(p_free), None)
        tip0 = tip_of(du_settle)
        j1 = int(np.argmax(np.abs(tip0)))
        level = float(abs(tip0[j1]))
        if band_for(level) > band_for(p_free) * (1 + 1e-9) and p.G.shape[1]:
            floor = (j1, float(np.sign(tip0[j1])), level)
            found2 = _least_settle_index(_LP(p, floor=floor), band_for(level), dwell_ok)
            if found2 is not None and found2[0] < found[0]:
                du_settle = found2[1]
                used = (found2[0], band_for(level), floor)
        du_settle = _polish(p, *used, du_settle)
    tip_settle = tip_of(du_settle)
    times, bands = settling_times(p.t, tip_settle, np.array([t_e]), sigma_tip, spec)
    settle = times[0] if found is not None else math.inf
    return EdgeLimit(
        edge_s=t_e,
        settling_time_s=float(settle),
        peak_tip_m=float(np.max(np.abs(tip_peak))),
        band_m=float(bands[0]),
        t=p.t,
        tip_settle=tip_settle,
        tip_peak=tip_peak,
        tau_settle=_commands(p, du_settle),
        tau_peak=_commands(p, du_peak),
    )


def _commands(p: _EdgeProblem, du: FloatArray) -> FloatArray:
    """The commanded torque at the window's samples (the hold before the reaction), N·m."""
    out = p.base_cmd.copy()
    keep = (p.cols >= 0) & (p.cols < p.t.size)
    out[p.cols[keep]] += du[keep]
    return out


def scenario_limit(
    model: RollModel,
    settings: Settings,
    scenario: Scenario,
    reaction_s: float = 0.0,
    spec: SettlingSpec | None = None,
    horizon_s: float = 10.0,
) -> LimitResult:
    """The limit of every edge of ``scenario`` (see the module docstring).

    Parameters
    ----------
    model : RollModel
        The plant (its J, K, B and true delay Td, s).
    settings : Settings
        Ts (``mpc.Ts``), τmax and span (``wing``), the IMU noise (the settling band's floor), substeps.
    scenario : Scenario
        The disturbance and the run length.
    reaction_s : float
        Reaction time after each edge, s (>= 0).
    spec : SettlingSpec, optional
        Settling-band parameters (metrics.py's by default).
    horizon_s : float
        Free commands over this long after the reaction, s; later ones cancel the known disturbance as
        it reaches the wing (a restriction that only matters if settling needs longer).
    """
    horizon_s = check_scalar("limit.horizon_s", horizon_s, low=0.0, low_open=True)
    reaction_s = check_scalar("--reaction", reaction_s, low=0.0, high=scenario.duration_s)
    edges = [float(e) for e in scenario.edges()]
    bounds = [*edges, scenario.duration_s]
    out = tuple(
        edge_limit(model, settings, scenario, t_e, t_next, reaction_s, spec, horizon_s)
        for t_e, t_next in itertools.pairwise(bounds)
    )
    return LimitResult(scenario=scenario.name, reaction_s=reaction_s, edges=out)


def limit_ratios(
    metric_rows: Sequence[Mapping[str, Any]], limits: Sequence[LimitResult] | Sequence[Mapping[str, Any]]
) -> dict[tuple[str, str], tuple[float, float]]:
    """Each controller's settling time and peak as a ratio to the limit of its scenario.

    Parameters
    ----------
    metric_rows : sequence of dict
        ``metrics.csv`` rows (``scenario``, ``controller``, ``settling_time_s``, ``peak_tip_m``).
    limits : sequence of LimitResult or ``limit.csv`` rows
        The limit per scenario; with several reaction times the smallest one (the oracle) is used.

    Returns
    -------
    dict
        ``(scenario, controller) -> (settle ratio, peak ratio)``; NaN where the limit is missing or zero (or
        its peak below :data:`MIN_PEAK_FOR_RATIO_M`), inf when the controller did not settle.
    """
    best: dict[str, tuple[float, float, float]] = {}
    for lim in limits:
        row = lim.row() if isinstance(lim, LimitResult) else lim
        sc, r = str(row["scenario"]), float(row["reaction_s"])
        if sc not in best or r < best[sc][0]:
            best[sc] = (r, float(row["settling_time_s"]), float(row["peak_tip_m"]))
    out: dict[tuple[str, str], tuple[float, float]] = {}
    for m in metric_rows:
        sc, c = str(m["scenario"]), str(m["controller"])
        if sc not in best:
            continue
        _, ls, lp = best[sc]
        out[(sc, c)] = (
            _ratio(float(m["settling_time_s"]), ls),
            _ratio(float(m["peak_tip_m"]), lp) if lp >= MIN_PEAK_FOR_RATIO_M else math.nan,
        )
    return out


def ratio_text(r: float) -> str:
    """A ratio to the limit as text: ``"2.1×"``, ``"did not settle"`` (inf) or ``"—"`` (no limit)."""
    if math.isnan(r):
        return "—"
    return "did not settle" if math.isinf(r) else f"{r:.2f}×"


def _ratio(value: float, limit: float) -> float:
    if not math.isfinite(limit) or limit <= 0.0 or math.isnan(value):
        return math.nan
    return value / limit


def limit_markdown(results: Sequence[LimitResult], model: RollModel, settings: Settings) -> str:
    """``limit.md``: what was computed, and the table."""
    lines = [
        "# The physical limit",
        "",
        (
            f"Plant J = {model.J:g} kg·m², K = {model.K:g} N·m/rad, B = {model.B:g} N·m·s/rad, Td = {model.delay:g} s; "
            f"τmax = {settings.wing.tau_max_Nm:g} N·m, Ts = {settings.mpc.Ts:g} s, IMU noise σ = "
            f"{settings.noise.imu_sigma_deg:g}° (the settling band's floor)."
        ),
        "",
        (
            "An oracle knows each disturbance from the moment it starts; its torque is piecewise constant at Ts, "
            "within ±τmax, may change only from the reaction time after the edge on and still waits out the delay. "
            "Least settling time (metrics.py's band) and least peak wingtip displacement, worst edge; computed by "
            "`cwstab limit` (LPs, docs/limit.md). For a smooth disturbance (a gust) the oracle also knows its future."
        ),
        "",
        "| scenario | reaction (s) | least settling (s) | least peak (m) |",
        "|---|---|---|---|",
    ]
    for r in results:
        st = "never" if math.isinf(r.settling_time_s) else f"{r.settling_time_s:.3g}"
        lines.append(f"| {r.scenario} | {r.reaction_s:g} | {st} | {r.peak_tip_m:.3g} |")
    return "\n".join(lines) + "\n"
