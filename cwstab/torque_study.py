"""When does the constrained MPC pay off? The torque-limit tuning study of ``compare.md``.

With the default weights the unconstrained MPC handles the torque limit "indirectly, by the
selection of Qc and Rc" (the paper, Section 4.2): its commands stay inside ±τmax on every
built-in scenario but the heaviest, so clipping costs nothing and the QP buys nothing. The study
re-runs the torque-limit scenario with more aggressive input weights, where the limit binds for
seconds, and reports constrained vs clipped unconstrained MPC side by side. Every number in it
is measured in the same ``cwstab compare`` run.

**On any plant** (issue 22): the scenario is the plant's own step where the limit binds —
``step_30lb`` (30 lb ≈ 734 N·m, 92 % of the wing's ±800 N·m) on the paper's wing, ``step_90pct`` (0.9 τmax,
:mod:`cwstab.simulate.plant_scenarios`) on any other plant — and the weights are multiples
(:data:`STUDY_R_TORQUE`) of the plant's default ``mpc.r_torque`` (:func:`cwstab.design.defaults.resolve_defaults`:
``(800 N·m / τmax)²``, 1 on the wing), so the wing's study is today's, unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from cwstab.config import Settings
from cwstab.controllers.registry import role_name
from cwstab.errors import CwstabError
from cwstab.metrics import Metrics
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import is_paper_wing

STUDY_SCENARIO = "step_30lb"
"""The scenario the study re-runs on the paper's wing (30 lb ≈ 734 N·m, 92 % of the default ±800 N·m)."""
PLANT_STUDY_SCENARIO = "step_90pct"
"""The scenario it re-runs on any other plant (0.9 τmax: the limit binds)."""
STUDY_R_TORQUE = (0.1, 0.03)
"""Input weights tried besides the configured one, as multiples of the plant's default ``mpc.r_torque`` (on the
wing, whose default is 1, the weights per (100 N·m)² themselves)."""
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
    r_ref: float = 1.0
    """The plant's default ``mpc.r_torque``, the unit of :data:`STUDY_R_TORQUE` (1 on the wing)."""
    tau_max_Nm: float = math.nan
    """τmax of the run, N·m (NaN: not recorded)."""


def study_scenario(model: RollModel | None) -> str:
    """The scenario the study re-runs for ``model``: :data:`STUDY_SCENARIO` on the paper's wing (or no model),
    :data:`PLANT_STUDY_SCENARIO` on any other plant (:func:`cwstab.simulate.plant_scenarios.is_paper_wing`)."""
    return STUDY_SCENARIO if is_paper_wing(model) else PLANT_STUDY_SCENARIO


def reference_weight(model: RollModel | None, settings: Settings) -> float:
    """The plant's default ``mpc.r_torque`` (per (100 N·m)²), the unit of the study's weights.

    The rule of :func:`cwstab.design.defaults.resolve_defaults` for ``model`` at ``[wing] tau_max_Nm``: 1 on the
    paper's wing (and without a model); ``(800 N·m / τmax)²`` when the plant has no time scale to resolve.
    """
    if model is None:
        return 1.0
    from cwstab.design.defaults import TAU_REF, resolve_defaults

    tau = settings.wing.tau_max_Nm
    try:
        _, defaults = resolve_defaults(model, tau, math.radians(settings.noise.imu_sigma_deg), settings.mpc.Ts)
    except CwstabError:
        return (TAU_REF / tau) ** 2
    return float(next(d.value for d in defaults if d.key == "mpc.r_torque"))


def study_weights(model: RollModel | None, settings: Settings) -> tuple[float, ...]:
    """The input weights the study tries besides the configured one: :data:`STUDY_R_TORQUE` × the plant's default."""
    ref = reference_weight(model, settings)
    return tuple(f if ref == 1.0 else f * ref for f in STUDY_R_TORQUE)


def study_settings(settings: Settings, model: RollModel | None = None) -> list[tuple[float, Settings]]:
    """``(r_torque, settings)`` for each study weight other than the configured one (``model``: the design model,
    whose default weight the study's are multiples of; none: the wing's)."""
    r0 = settings.mpc.r_torque
    return [
        (r, dataclasses.replace(settings, mpc=dataclasses.replace(settings.mpc, r_torque=r)))
        for r in study_weights(model, settings)
        if not math.isclose(r, r0)
    ]


def study_note(scenario: str, tau_max_Nm: float | None = None) -> str:
    """One paragraph saying what the study ran, worded for the plant at hand (its scenario and τmax)."""
    tm = f" = {tau_max_Nm:g} N·m" if tau_max_Nm is not None and math.isfinite(tau_max_Nm) else ""
    if scenario == STUDY_SCENARIO:
        what = f"the 30 lb weight step (≈ 734 N·m, 92 % of the paper's ±τmax{tm})"
    elif scenario == PLANT_STUDY_SCENARIO:
        what = f"the plant's step of 0.9 τmax{tm} (`{scenario}`)"
    else:
        what = f"`{scenario}`"
    return (
        f"Torque-limit study: {what} re-run with both MPCs at more aggressive input weights (`mpc.r_torque` "
        f"{' and '.join(f'{f:g}' for f in STUDY_R_TORQUE)} × the plant's default, the configured one first), where "
        "the ±τmax limit binds; IAE gain is the constrained MPC's improvement over the clipped unconstrained one "
        "(positive = constrained better)."
    )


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

    tm = f"±τmax = ±{study.tau_max_Nm:g} N·m" if math.isfinite(study.tau_max_Nm) else "±τmax"
    lines = [
        f"## Torque limit: when does the constrained MPC pay off? ({study.scenario})",
        "",
        (
            f"The same scenario with both MPCs for several input weights `mpc.r_torque` (the configured one first; "
            f"the others {' and '.join(f'{f:g}' for f in STUDY_R_TORQUE)} × the plant's default "
            f"{study.r_ref:.4g}, where the {tm} limit binds); the observer and all other settings unchanged."
        ),
        "",
        "| r_torque | × default | controller | settling (s) | IAE (m·s) | saturated | constrained IAE gain |",
        "|---|---|---|---|---|---|---|",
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
                f"| {r:g} | {r / study.r_ref:.3g} | `{name}` | {num(m.settling_time_s, '.3g')} | {m.iae_m_s:.4f} | "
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
