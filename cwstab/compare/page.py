"""``compare.md``: the settings, the metrics table, the torque-limit paragraphs, the study and the figures."""

from __future__ import annotations

import math

from cwstab.compare.run import CompareResult
from cwstab.compare.table import md_table, metrics_table
from cwstab.controllers.registry import role_name
from cwstab.torque_study import study_markdown

TORQUE_LIMIT_SCENARIOS = ("step_25lb", "step_30lb", "step_90pct")
"""The scenarios whose constrained-vs-clipped difference ``compare.md`` spells out."""


def _md_num(v: float | int, digits: int = 3) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "did not settle"
    if isinstance(v, float) and math.isnan(v):
        return "—"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def torque_limit_paragraph(result: CompareResult, scenario: str) -> str:
    """A short paragraph: by how much the constrained MPC beats the clipped unconstrained one."""
    key_c, key_u = (scenario, role_name("proposed")), (scenario, role_name("clipped"))
    if key_c not in result.metrics or key_u not in result.metrics:
        return ""
    mc, mu = result.metrics[key_c], result.metrics[key_u]

    def rel(a: float, b: float) -> str:
        if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            return "n/a"
        return f"{100.0 * (b - a) / b:+.1f} %"

    sat = max(mc.saturated_frac, mu.saturated_frac)
    binds = "binds" if sat > 0 else "does not bind"
    tau_max = result.runs[key_c].tau_max
    return (
        f"**Torque limit ({scenario}).** The ±{tau_max:g} N·m limit {binds} (saturated samples: "
        f"constrained {100 * mc.saturated_frac:.1f} %, unconstrained {100 * mu.saturated_frac:.1f} %). "
        "Constrained MPC vs the clipped unconstrained MPC (positive = constrained better): "
        f"peak wingtip displacement {mc.peak_tip_m:.3f} m vs {mu.peak_tip_m:.3f} m "
        f"({rel(mc.peak_tip_m, mu.peak_tip_m)}), "
        f"IAE {mc.iae_m_s:.3f} vs {mu.iae_m_s:.3f} m·s ({rel(mc.iae_m_s, mu.iae_m_s)}), "
        f"settling time {_md_num(mc.settling_time_s)} s vs {_md_num(mu.settling_time_s)} s "
        f"({rel(mc.settling_time_s, mu.settling_time_s)})."
    )


def figure_name(scenario: str) -> str:
    """File name of a scenario's figure."""
    return f"compare_{scenario}.png"


def compare_markdown(result: CompareResult) -> str:
    """``compare.md``: settings summary, the metrics table, the torque-limit paragraph and figures."""
    pm, dm = result.plant_model, result.model
    plant_td = f"{pm.Td:g} s" if pm.Td is not None else "n/a"
    plant_line = (
        f"Plant: `{result.plant}` (J = {pm.J:g} kg·m², K = {pm.K:g} N·m/rad, B = {pm.B:g} N·m·s/rad, "
        f"Td = {plant_td}); controllers designed on J = {dm.J:g}, K = {dm.K:g}, B = {dm.B:g}, "
        f"Td = {dm.Td} s."
    )
    settle_line = (
        "Settling: the true wingtip displacement is back inside max(5 % of the peak after each disturbance "
        "edge, the IMU noise σ at the wingtip, 1 mm) for good (≥ 1 s before the next edge); the worst edge "
        "is shown."
    )
    head = ["# Controller comparison", "", plant_line, "", settle_line, ""]
    body = [*head, *md_table(metrics_table(result.records(), sort=False, ratios=result.ratios())), ""]
    for scenario in TORQUE_LIMIT_SCENARIOS:
        para = torque_limit_paragraph(result, scenario)
        if para:
            body += [para, ""]
    if result.study is not None:
        body += [study_markdown(result.study)]
    body += ["## Figures", ""]
    for sc in result.scenarios:
        body += [f"### {sc.name}", "", sc.description, "", f"![{sc.name}]({figure_name(sc.name)})", ""]
    return "\n".join(body)
