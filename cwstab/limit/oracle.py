"""The oracle's limit per disturbance edge and per scenario: least settling time and least peak, with trajectories.

:func:`edge_limit` solves one edge's LPs (:mod:`cwstab.limit.problem`) and measures the solution with
:func:`cwstab.metrics.settling_times`; :func:`scenario_limit` does every edge of a scenario and keeps the worst
in :class:`LimitResult` (one ``limit.csv`` row). The method is stated in :mod:`cwstab.limit`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.errors import SolverError
from cwstab.limit.problem import MinimaxLP, edge_problem, least_settle_index, polish, window_commands
from cwstab.metrics import SettlingSpec, plant_settling, settling_times
from cwstab.model import RollModel
from cwstab.ranges import check_lp_size
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray, check_scalar

LIMIT_COLUMNS = ("scenario", "reaction_s", "settling_time_s", "peak_tip_m")
"""Columns of ``limit.csv``, exactly."""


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
        """Worst least settling time over the edges, s (NaN without an edge; an edge without a sample is left out)."""
        return max((e.settling_time_s for e in self.edges if not math.isnan(e.settling_time_s)), default=math.nan)

    @property
    def peak_tip_m(self) -> float:
        """Largest least peak over the edges, m (NaN without an edge)."""
        return max((e.peak_tip_m for e in self.edges if not math.isnan(e.peak_tip_m)), default=math.nan)

    def row(self) -> dict[str, str | float]:
        """The ``limit.csv`` row."""
        return {
            "scenario": self.scenario,
            "reaction_s": self.reaction_s,
            "settling_time_s": self.settling_time_s,
            "peak_tip_m": self.peak_tip_m,
        }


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
    Ts = settings.mpc.Ts
    rows = math.ceil(t_next / Ts - 1e-9) - math.floor(t_e / Ts + 1e-9)  # the window's samples (edge_problem)
    # cvxpy forms the weighted |tip| rows densely (window × window) beside G (window × free commands)
    check_lp_size(
        f"limit: scenario {scenario.name!r}, edge at {t_e:g} s",
        rows,
        rows + min(rows, max(1, round(horizon_s / Ts))),
        "raise mpc.Ts or shorten the scenario",
    )
    p = edge_problem(model, settings, scenario, t_e, t_next, reaction_s, horizon_s)
    sigma_tip = float(np.deg2rad(settings.noise.imu_sigma_deg)) * settings.wing.arm_m
    m = p.t.size
    if m == 0:  # the next edge comes before the first sample after this one: nothing to settle (as in metrics)
        empty = np.zeros(0)
        return EdgeLimit(t_e, math.nan, math.nan, math.nan, empty, empty, empty, empty, empty)
    tip_of = (lambda du: p.free + p.G @ du) if p.G.shape[1] else (lambda du: p.free.copy())
    # least peak
    peak_lp = MinimaxLP(p)
    res = peak_lp.solve(np.ones(m))
    if res is None:  # the least-peak LP has no constraint but the bounds: feasible unless numerically lost
        raise SolverError(
            f"limit: scenario {scenario.name!r}, edge at {t_e:g} s: the least-peak LP was reported infeasible "
            f"(τmax = {settings.wing.tau_max_Nm:g} N·m); check --tau-max and the model's scale"
        )
    du_peak = res[1]
    tip_peak = tip_of(du_peak)
    # least settle: band from the peak no admissible torque can avoid, then widened to the solution's peak
    p_free = float(np.max(np.abs(p.free[: max(p.unaffected, 1)])))

    def band_for(peak: float) -> float:
        return max(spec.band_frac * peak, spec.noise_factor * sigma_tip, spec.min_band_m)

    # the last index that leaves the dwell before the window ends; a window shorter than the dwell (the next
    # edge too close) settles only if it never leaves the band (metrics.settling_times: 0 s, else inf)
    dwelling = np.flatnonzero(p.t[-1] - p.t >= spec.min_dwell_s - 1e-9) if m else np.zeros(0, dtype=np.int64)
    dwell_ok = int(dwelling[-1]) if dwelling.size else 0
    found = least_settle_index(peak_lp, band_for(p_free), dwell_ok)
    du_settle = found[1] if found is not None else du_peak
    if found is not None:
        used: tuple[int, float, tuple[int, float, float] | None] = (found[0], band_for(p_free), None)
        tip0 = tip_of(du_settle)
        j1 = int(np.argmax(np.abs(tip0)))
        level = float(abs(tip0[j1]))
        if band_for(level) > band_for(p_free) * (1 + 1e-9) and p.G.shape[1]:
            floor = (j1, float(np.sign(tip0[j1])), level)
            found2 = least_settle_index(MinimaxLP(p, floor=floor), band_for(level), dwell_ok)
            if found2 is not None and found2[0] < found[0]:
                du_settle = found2[1]
                used = (found2[0], band_for(level), floor)
        du_settle = polish(p, *used, du_settle)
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
        tau_settle=window_commands(p, du_settle),
        tau_peak=window_commands(p, du_peak),
    )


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
        Settling-band parameters (by default scaled with the plant: :func:`cwstab.metrics.plant_settling`).
    horizon_s : float
        Free commands over this long after the reaction, s; later ones cancel the known disturbance as
        it reaches the wing (a restriction that only matters if settling needs longer).
    """
    horizon_s = check_scalar("limit.horizon_s", horizon_s, low=0.0, low_open=True)
    spec = spec or plant_settling(model, settings)
    reaction_s = check_scalar("--reaction", reaction_s, low=0.0, high=scenario.duration_s)
    edges = [float(e) for e in scenario.edges()]
    bounds = [*edges, scenario.duration_s]
    out = tuple(
        edge_limit(model, settings, scenario, t_e, t_next, reaction_s, spec, horizon_s)
        for t_e, t_next in itertools.pairwise(bounds)
    )
    return LimitResult(scenario=scenario.name, reaction_s=reaction_s, edges=out)
