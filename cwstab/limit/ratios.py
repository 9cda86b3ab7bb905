"""A controller measured against the limit: ratios of settling time and peak, their text, and ``limit.md``.

Reads :class:`~cwstab.limit.oracle.LimitResult` objects or ``limit.csv`` rows alike (compare, report and tune
use it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from cwstab.config import Settings
from cwstab.limit.causal import CausalLimit
from cwstab.limit.oracle import LimitResult
from cwstab.model import RollModel

MIN_PEAK_FOR_RATIO_M = 0.01
"""A limit peak below this (a gust the oracle cancels) gives no peak ratio, m."""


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


def settle_text(settle_s: float) -> str:
    """A least settling time for a table: three digits, or "never" (no admissible command settles)."""
    return "never" if math.isinf(settle_s) else f"{settle_s:.3g}"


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
        lines.append(f"| {r.scenario} | {r.reaction_s:g} | {settle_text(r.settling_time_s)} | {r.peak_tip_m:.3g} |")
    return "\n".join(lines) + "\n"


def causal_markdown(results: Sequence[CausalLimit]) -> str:
    """The causal-limit section of ``limit.md`` (empty without results)."""
    if not results:
        return ""
    r0 = results[0]
    lines = [
        "",
        "## The causal limit (linear controllers)",
        "",
        (
            "A controller sees the wind only through the IMU. Least settling time any linear time-invariant "
            f"controller reaches on this plant with at most {r0.chatter_cap_Nm:g} N·m of torque chatter (steady-state "
            f"RMS from the IMU noise), its mean response judged with the band less {r0.noise_margin:g} × its tip "
            f"noise RMS, peaks within {r0.peak_factor:g}× the uncontrolled wing's; an SOCP over the Youla parameter "
            f"({r0.n_taps} taps; `cwstab limit --causal-chatter`, docs/limit.md)."
        ),
        "",
        "| scenario | causal least settling (s) | its chatter (N·m) | its tip noise RMS (mm) |",
        "|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.scenario} | {settle_text(r.settling_time_s)} | {r.chatter_Nm:.3g} | {1e3 * r.tip_noise_rms_m:.3g} |"
        )
    return "\n".join(lines) + "\n"
