"""The paper-claims table: each claim of the paper next to what cwstab measured on the same scenario.

Nothing here is typed in: every "met / not met" is computed from the metrics and trajectories of
the run being reported, against the criteria of :class:`ClaimCriteria` (stated in the table, so
a reader can disagree with a tolerance rather than with a hidden number). A claim whose data is
missing (scenario or controller not run) is reported as "no data", never as met.

The claims (Helwa, Esser, Schoellig: *Estimation-based MPC for automatic crosswind stabilization
of hybrid aerial vehicles*):

1. PID does not settle within ≈ 60 s after a 15 lb weight (§6, Fig. 8).
2. The estimation-based MPC settles in about 6 s (§5.2: 6–8 s; §6, Figs. 8 and 9).
3. It shortens the response time by 80–90 % compared with the PID (abstract, §1).
4. Unconstrained MPC performs slightly worse than constrained MPC (§6, Figs. 10–11); checked on the
   paper's 15 lb step and square gust, and on the 30 lb step where the ±τmax limit binds.
5. The estimator tracks weight steps of 500–600 N·m (§6, Fig. 7).
6. A significantly lower peak than the PID's (§6, the experiments; docs/control.md, "Note on the peak"): the
   15 lb peak of the constrained MPC next to the PID's, whatever it is; re-judged with the best sensor set
   when a ``cwstab compare --sensors`` run is present (:func:`sensor_peak_claim`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cwstab.controllers.registry import role_name
from cwstab.metrics import SettlingSpec
from cwstab.validate import check_scalar

if TYPE_CHECKING:
    from cwstab.artifacts.metrics_csv import MetricsRecord as MetricRow
    from cwstab.artifacts.trajectories_csv import Trajectory

Key = tuple[str, str]
"""(scenario, controller)."""

PID, UNC, CON = role_name("baseline"), role_name("clipped"), role_name("proposed")
"""The paper's PID, its clipped unconstrained MPC and its constrained MPC (by their registry roles)."""


@dataclass(frozen=True)
class ClaimCriteria:
    """The tolerances that turn a paper claim into a pass/fail test (all stated in the report)."""

    pid_no_settle_s: float = 60.0
    """Claim 1 holds if the PID's settling time is at least this, s, or it never settles in the run."""
    mpc_settle_max_s: float = 8.0
    """Claim 2 holds if the constrained MPC settles within this, s (the paper: "about 6 s", "6–8 s")."""
    reduction_min: float = 0.80
    """Claim 3 holds if 1 − t_MPC/t_PID is at least this (a lower bound when the PID never settles)."""
    unconstrained_better_tol: float = 0.01
    """Claim 4: unconstrained may beat constrained by at most this fraction (numerically equal counts)."""
    unconstrained_worse_max: float = 0.25
    """Claim 4: "slightly worse" means at most this fraction worse (IAE and settling time)."""
    est_after_edge_s: float = 3.0
    """Claim 5: the estimate is checked from this long after each edge to the next edge, s."""
    est_avg_s: float = 1.0
    """Claim 5: trailing moving average of the estimate, s (the paper plots a filtered estimate)."""
    est_tol_frac: float = 0.10
    """Claim 5 holds if |avg τ̂w − τw| stays within this fraction of the step size."""
    peak_lower_min: float = 0.20
    """Claim 6: "significantly lower peak" means 1 − peak_MPC/peak_PID of at least this."""

    def __post_init__(self) -> None:
        for name in ("pid_no_settle_s", "mpc_settle_max_s", "est_after_edge_s", "est_avg_s"):
            check_scalar(f"claims.{name}", getattr(self, name), low=0.0, low_open=True)
        for name in (
            "reduction_min",
            "unconstrained_better_tol",
            "unconstrained_worse_max",
            "est_tol_frac",
            "peak_lower_min",
        ):
            check_scalar(f"claims.{name}", getattr(self, name), low=0.0, high=1.0)


@dataclass(frozen=True)
class Claim:
    """One row of the paper-claims table."""

    claim: str
    """The paper's claim, in its words."""
    where: str
    """Where in the paper."""
    scenario: str
    """The cwstab scenario it is checked on."""
    measured: str
    """What this run measured (numbers from the metrics / trajectories)."""
    criterion: str
    """How met / not met is decided."""
    met: bool | None
    """``None``: the data needed is missing."""

    @property
    def status(self) -> str:
        """``"met"``, ``"not met"`` or ``"no data"``."""
        return "no data" if self.met is None else ("met" if self.met else "not met")


def _s(x: float) -> str:
    return "not settled" if math.isinf(x) else ("n/a" if math.isnan(x) else f"{x:.1f} s")


def _windows(edges: Sequence[float], t_end: float) -> list[float]:
    """Length of each edge's settling window (to the next edge or the end of the run), s."""
    ends = [*edges[1:], t_end]
    return [b - a for a, b in zip(edges, ends, strict=True)]


def _no_data(claim: str, where: str, scenario: str, criterion: str, missing: str) -> Claim:
    return Claim(claim, where, scenario, f"no data ({missing} not in this run)", criterion, None)


def _pid_claim(m: Mapping[Key, MetricRow], windows: Mapping[str, list[float]], c: ClaimCriteria) -> Claim:
    sc = "step_15lb"
    claim, where = "PID does not settle within ≈ 60 s (15 lb weight)", "§6, Fig. 8"
    crit = f"PID settling ≥ {c.pid_no_settle_s:g} s, or not settled by the end of the run"
    if (sc, PID) not in m:
        return _no_data(claim, where, sc, crit, f"{sc}/pid")
    ts = m[(sc, PID)].settling_time_s
    if math.isinf(ts):
        win = min(windows.get(sc, [math.nan]))
        measured = f"PID not settled in the {win:.0f} s after the weight"
        return Claim(claim, where, sc, measured, crit, True)
    return Claim(claim, where, sc, f"PID settles in {_s(ts)}", crit, bool(ts >= c.pid_no_settle_s))


def _settle_claim(m: Mapping[Key, MetricRow], sc: str, where: str, c: ClaimCriteria) -> Claim:
    claim = "estimation-based MPC settles in about 6 s"
    crit = f"constrained MPC settling ≤ {c.mpc_settle_max_s:g} s (worst edge)"
    if (sc, CON) not in m:
        return _no_data(claim, where, sc, crit, f"{sc}/mpc_constrained")
    ts = m[(sc, CON)].settling_time_s
    ok = math.isfinite(ts) and ts <= c.mpc_settle_max_s
    return Claim(claim, where, sc, f"constrained MPC settles in {_s(ts)}", crit, bool(ok))


def _reduction_claim(
    m: Mapping[Key, MetricRow], windows: Mapping[str, list[float]], sc: str, c: ClaimCriteria
) -> Claim:
    claim, where = "80–90 % shorter response time than PID", "abstract, §1"
    crit = f"1 − t_MPC/t_PID ≥ {100 * c.reduction_min:.0f} % (constrained MPC)"
    for ctrl in (PID, CON):
        if (sc, ctrl) not in m:
            return _no_data(claim, where, sc, crit, f"{sc}/{ctrl}")
    t_pid, t_mpc = m[(sc, PID)].settling_time_s, m[(sc, CON)].settling_time_s
    if not math.isfinite(t_mpc):
        return Claim(claim, where, sc, f"MPC settling {_s(t_mpc)}", crit, False)
    if math.isinf(t_pid):
        # not settled: its settling time exceeds (window − dwell) of the edge that failed
        bound = min(windows.get(sc, [math.nan])) - SettlingSpec().min_dwell_s
        red = 1.0 - t_mpc / bound if bound > 0 else math.nan
        measured = f"≥ {100 * red:.0f} % (MPC {_s(t_mpc)}; PID not settled, > {bound:.0f} s)"
        return Claim(claim, where, sc, measured, crit, bool(red >= c.reduction_min))
    red = 1.0 - t_mpc / t_pid
    measured = f"{100 * red:.0f} % (MPC {_s(t_mpc)} vs PID {_s(t_pid)})"
    return Claim(claim, where, sc, measured, crit, bool(red >= c.reduction_min))


def _ratio(a: float, b: float) -> float:
    """a / b with inf/inf = 1 and x/0 = inf."""
    if math.isinf(a) and math.isinf(b):
        return 1.0
    if b == 0:
        return 1.0 if a == 0 else math.inf
    return a / b


def _unconstrained_claim(m: Mapping[Key, MetricRow], sc: str, c: ClaimCriteria, where: str) -> Claim:
    claim = "unconstrained MPC slightly worse than constrained"
    lo, hi = 1.0 - c.unconstrained_better_tol, 1.0 + c.unconstrained_worse_max
    crit = f"unconstrained/constrained IAE and settling both in [{lo:.2f}, {hi:.2f}]"
    for ctrl in (UNC, CON):
        if (sc, ctrl) not in m:
            return _no_data(claim, where, sc, crit, f"{sc}/{ctrl}")
    u, k = m[(sc, UNC)], m[(sc, CON)]
    r_iae = _ratio(u.iae_m_s, k.iae_m_s)
    r_set = _ratio(u.settling_time_s, k.settling_time_s)
    measured = (
        f"IAE {u.iae_m_s:.3g} vs {k.iae_m_s:.3g} m·s (×{r_iae:.2f}); "
        f"settling {_s(u.settling_time_s)} vs {_s(k.settling_time_s)} (×{r_set:.2f})"
    )
    ok = all(lo <= r <= hi for r in (r_iae, r_set))
    return Claim(claim, where, sc, measured, crit, bool(ok))


PEAK_CLAIM = "significantly lower peak than PID (15 lb weight)"
PEAK_WHERE = "§6 (experiments)"


def _peak_claim(
    mpc: MetricRow | None, pid: MetricRow | None, sc: str, c: ClaimCriteria, claim: str = PEAK_CLAIM, note: str = ""
) -> Claim:
    crit = f"1 − peak_MPC/peak_PID ≥ {100 * c.peak_lower_min:.0f} % (constrained MPC)"
    if mpc is None or pid is None:
        return _no_data(claim, PEAK_WHERE, sc, crit, f"{sc}/{CON if mpc is None else PID}")
    p_mpc, p_pid = mpc.peak_tip_m, pid.peak_tip_m
    red = 1.0 - p_mpc / p_pid if p_pid > 0 and math.isfinite(p_pid + p_mpc) else math.nan
    measured = f"peak {100 * p_mpc:.1f} cm (MPC) vs {100 * p_pid:.1f} cm (PID): {100 * red:.0f} % lower{note}"
    return Claim(claim, PEAK_WHERE, sc, measured, crit, bool(math.isfinite(red) and red >= c.peak_lower_min))


def sensor_peak_claim(
    records: Sequence[tuple[str, MetricRow]], criteria: ClaimCriteria | None = None, sc: str = "step_15lb"
) -> Claim | None:
    """Claim 6 re-judged with the sensor set whose constrained MPC has the least peak on ``sc`` (rows of
    ``sensor_metrics.csv``: (sensor set, record)); the PID of the same set (else of the first set that ran it).
    None without a constrained-MPC row of ``sc``."""
    c = criteria or ClaimCriteria()
    con = [(r.peak_tip_m, i, n, r) for i, (n, r) in enumerate(records) if r.scenario == sc and r.controller == CON]
    con = [x for x in con if math.isfinite(x[0])]
    if not con:
        return None
    _, _, best, mpc = min(con, key=lambda x: (x[0], x[1]))
    pids = [(n, r) for n, r in records if r.scenario == sc and r.controller == PID]
    pid = next((r for n, r in pids if n == best), pids[0][1] if pids else None)
    return _peak_claim(mpc, pid, sc, c, f"{PEAK_CLAIM}, best sensor set `{best}`", f" (of {len(con)} sets)")


def _trailing_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving average over ``n`` samples (NaN where fewer than n are available)."""
    out = np.full(x.shape, np.nan)
    if n <= x.size:
        c = np.cumsum(np.insert(x, 0, 0.0))
        out[n - 1 :] = (c[n:] - c[:-n]) / n
    return out


def estimator_errors(traj: Trajectory, edges: Sequence[float], c: ClaimCriteria) -> list[tuple[float, float, float]]:
    """Per edge: (step size N·m, worst relative error from ``est_after_edge_s`` on, time to stay within tol s).

    The error is |trailing-average τ̂w − τw| / |Δτw| over [edge + est_after_edge_s, next edge);
    the time is the first instant after the edge from which the error stays within ``est_tol_frac``
    until the next edge (``inf`` if never).
    """
    t, tw = traj.t, traj.tau_w
    if t.size < 2:
        return []
    dt = float(np.median(np.diff(t)))
    avg = _trailing_mean(traj.tau_w_hat, max(1, round(c.est_avg_s / dt)))
    out = []
    ends = [*edges[1:], float(t[-1]) + dt]
    for e, nxt in zip(edges, ends, strict=True):
        before = tw[t < e]
        after = tw[(t >= e) & (t < nxt)]
        if before.size == 0 or after.size == 0:
            continue
        step = float(after[-1] - before[-1])
        if step == 0.0:
            continue
        rel = np.abs(avg - tw) / abs(step)
        sel = (t >= e + c.est_after_edge_s) & (t < nxt)
        worst = float(np.max(rel[sel])) if np.any(sel) and not np.all(np.isnan(rel[sel])) else math.nan
        win = (t >= e) & (t < nxt)
        bad = np.flatnonzero(~(rel[win] <= c.est_tol_frac))  # NaN counts as outside
        tw_in = t[win]
        if bad.size == 0:
            t_in = 0.0
        elif bad[-1] + 1 < tw_in.size:
            t_in = float(tw_in[bad[-1] + 1] - e)
        else:
            t_in = math.inf
        out.append((step, worst, t_in))
    return out


def _estimator_claim(
    tr: Mapping[Key, Trajectory], edges: Mapping[str, Sequence[float]], sc: str, c: ClaimCriteria
) -> Claim:
    claim, where = "the estimator tracks 500–600 N·m weight steps", "§6, Fig. 7"
    crit = (
        f"|{c.est_avg_s:g}-s mean of the τw estimate − τw| ≤ {100 * c.est_tol_frac:.0f} % of the step "
        f"from {c.est_after_edge_s:g} s after each edge"
    )
    key = (sc, CON)
    if key not in tr or sc not in edges:
        return _no_data(claim, where, sc, crit, f"{sc}/mpc_constrained trajectory")
    errs = estimator_errors(tr[key], edges[sc], c)
    if not errs or any(math.isnan(w) for _, w, _ in errs):
        return _no_data(claim, where, sc, crit, "a wind-torque estimate after each edge")
    parts = [
        f"step {s:+.0f} N·m: worst {100 * w:.1f} %, within {100 * c.est_tol_frac:.0f} % after "
        + ("never" if math.isinf(ti) else f"{ti:.1f} s")
        for s, w, ti in errs
    ]
    ok = all(w <= c.est_tol_frac for _, w, _ in errs)
    return Claim(claim, where, sc, "; ".join(parts), crit, bool(ok))


def compute_claims(
    metrics: Mapping[Key, MetricRow],
    trajectories: Mapping[Key, Trajectory],
    edges: Mapping[str, Sequence[float]],
    criteria: ClaimCriteria | None = None,
) -> tuple[Claim, ...]:
    """The paper-claims table, computed from one run's metrics and trajectories.

    Parameters
    ----------
    metrics : mapping (scenario, controller) → MetricRow
        Rows of ``metrics.csv``.
    trajectories : mapping (scenario, controller) → Trajectory
        Runs of ``trajectories.csv``.
    edges : mapping scenario → sequence of float
        Disturbance-change times of each scenario, s.
    criteria : ClaimCriteria, optional
        The tolerances (defaults documented on the class).
    """
    c = criteria or ClaimCriteria()
    windows: dict[str, list[float]] = {}
    for (sc, _ctrl), traj in trajectories.items():
        if sc in edges and edges[sc] and traj.t.size > 1:
            t_end = float(traj.t[-1]) + float(traj.t[1] - traj.t[0])
            windows[sc] = _windows(list(edges[sc]), t_end)
    return (
        _pid_claim(metrics, windows, c),
        _settle_claim(metrics, "step_15lb", "§6, Fig. 8", c),
        _settle_claim(metrics, "square_gust_15lb", "§6, Fig. 9", c),
        _reduction_claim(metrics, windows, "step_15lb", c),
        _reduction_claim(metrics, windows, "square_gust_15lb", c),
        _unconstrained_claim(metrics, "step_15lb", c, "§6, Fig. 10"),
        _unconstrained_claim(metrics, "square_gust_15lb", c, "§6, Fig. 11"),
        _unconstrained_claim(metrics, "step_30lb", c, "§6 (where the torque limit binds)"),
        _estimator_claim(trajectories, edges, "step_25lb", c),
        _peak_claim(metrics.get(("step_15lb", CON)), metrics.get(("step_15lb", PID)), "step_15lb", c),
    )
