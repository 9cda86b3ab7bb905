"""When does the constrained MPC pay off? The torque-limit tuning study of ``compare.md``.

With the default weights the unconstrained MPC handles the torque limit "indirectly, by the
selection of Qc and Rc" (the paper, Section 4.2): its commands stay inside ±τmax on every
built-in scenario but the heaviest, so clipping costs nothing and the QP buys nothing. The study
re-runs the torque-limit scenario with more aggressive input weights, where the limit binds for
seconds, and reports constrained vs clipped unconstrained MPC side by side. Every number in it
is measured in the same ``cwstab compare`` run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from cwstab.config import Settings
from cwstab.controllers.registry import role_name
from cwstab.metrics import Metrics

STUDY_SCENARIO = "step_30lb"
"""The scenario the study re-runs (30 lb ≈ 734 N·m, 92 % of the default ±800 N·m)."""
STUDY_R_TORQUE = (0.1, 0.03)
"""Input weights (per (100 N·m)²) tried besides the configured one."""
MPC_NAMES = (role_name("clipped"), role_name("proposed"))
"""The two MPCs the study compares: the clipped unconstrained one, then the constrained one (registry roles)."""


@dataclass(frozen=True)
class TorqueStudy:
    """Metrics of both MPCs on one scenario for several input weights.

    Attributes
    ----------
    scenario : str
        Scenario name.
    r_values : tuple of float
        Input weights, the configured one first.
    metrics : dict (r_torque, controller) → Metrics
    """

    scenario: str
    r_values: tuple[float, ...]
    metrics: dict[tuple[float, str], Metrics]


def study_settings(settings: Settings) -> list[tuple[float, Settings]]:
    """``(r_torque, settings)`` for each study weight other than the configured one."""
    r0 = settings.mpc.r_torque
    return [
        (r, dataclasses.replace(settings, mpc=dataclasses.replace(settings.mpc, r_torque=r)))
        for r in STUDY_R_TORQUE
        if not math.isclose(r, r0)
    ]


def _gain(better: float, worse: float) -> float:
    """Relative improvement of ``better`` over ``worse`` (positive = lower is better)."""
    if not (math.isfinite(better) and math.isfinite(worse)) or worse == 0:
        return math.nan
    return (worse - better) / worse


def study_markdown(study: TorqueStudy) -> str:
    """The study as a Markdown section: a table and a computed conclusion."""

    def num(v: float, fmt: str) -> str:
        if math.isinf(v):
            return "did not settle"
        return "—" if math.isnan(v) else format(v, fmt)

    lines = [
        f"## Torque limit: when does the constrained MPC pay off? ({study.scenario})",
        "",
        (
            "The same scenario with both MPCs for several input weights `mpc.r_torque` (the configured one first); "
            "the observer and all other settings unchanged."
        ),
        "",
        "| r_torque | controller | settling (s) | IAE (m·s) | saturated | constrained IAE gain |",
        "|---|---|---|---|---|---|",
    ]
    best = (math.nan, math.nan)
    for r in study.r_values:
        mu, mc = study.metrics[(r, MPC_NAMES[0])], study.metrics[(r, MPC_NAMES[1])]
        g = _gain(mc.iae_m_s, mu.iae_m_s)
        if math.isnan(best[1]) or (not math.isnan(g) and g > best[1]):
            best = (r, g)
        for name, m in ((MPC_NAMES[0], mu), (MPC_NAMES[1], mc)):
            gain = f"{100 * g:+.1f} %" if name == MPC_NAMES[1] and not math.isnan(g) else ""
            lines.append(
                f"| {r:g} | `{name}` | {num(m.settling_time_s, '.3g')} | {m.iae_m_s:.4f} | "
                f"{100 * m.saturated_frac:.1f} % | {gain} |"
            )
    r0 = study.r_values[0]
    g0 = _gain(study.metrics[(r0, MPC_NAMES[1])].iae_m_s, study.metrics[(r0, MPC_NAMES[0])].iae_m_s)
    sat_best = study.metrics[(best[0], MPC_NAMES[0])].saturated_frac
    lines += [
        "",
        (
            f"With the configured weight ({r0:g}) the constrained MPC's IAE is {100 * g0:+.1f} % against the "
            f"clipped unconstrained one; the largest gain measured here is {100 * best[1]:+.1f} % at r_torque = "
            f"{best[0]:g}, where the clipped unconstrained MPC sits at the limit on {100 * sat_best:.1f} % of the "
            "samples. Positive means the constrained MPC is better."
        ),
        "",
    ]
    return "\n".join(lines)
