"""The report's robustness section, from a ``cwstab sweep`` directory (``cwstab report --sweep DIR``).

It states how the ensemble was drawn, the per-scenario × controller summary of ``summary.csv`` (settling
percentiles, peaks, saturation, unstable and not-settled fractions with their Wilson 95 % intervals), one
sentence per controller on instability, and the settling-time CDFs (copied next to the report).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from cwstab.artifacts.sweep import read_sweep
from cwstab.sweep.page import summary_markdown


def robustness_section(sweep_dir: Path, stage: Path) -> str:
    """Markdown of the section; its figures are copied into ``stage/figures/``."""
    data = read_sweep(sweep_dir)
    m = data.meta
    lines = [
        "## Robustness (Monte Carlo sweep)",
        "",
        (
            f"{m['samples']} plants drawn from {m['source']}, IMU noise σ = {m['imu_sigma_deg']:g}° with a seed per "
            f"sample, scenarios {', '.join(m['scenarios'])}; plant `{m['plant']}`; {m['steps']:,} closed-loop steps in "
            f"{m['seconds']:.1f} s on {m['where']} (`cwstab sweep`, {sweep_dir}). Unstable = the linear closed loop of "
            "the controller on that plant has a pole on or outside the unit circle; not settled = infinite settling "
            "time (under turbulence the rule). Intervals: Wilson 95 %."
        ),
        "",
        *summary_markdown(data.summary),
        "",
    ]
    s = data.summary
    for ctl in dict.fromkeys(s["controller"]):
        g = s[s["controller"] == ctl].iloc[0]
        lines.append(
            f"- `{ctl}`: unstable on {100 * g.unstable_frac:.2f} % of the plants "
            f"(95 % interval {100 * g.unstable_lo95:.2f}–{100 * g.unstable_hi95:.2f} %)."
        )
    lines.append("")
    figdir = stage / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    for sc in m["scenarios"]:
        src = Path(sweep_dir) / f"cdf_settle_{sc}.png"
        if src.is_file():
            name = f"sweep_cdf_settle_{sc}.png"
            shutil.copyfile(src, figdir / name)
            lines += [f"![Settling-time CDF over the ensemble, {sc}](figures/{name})", ""]
    return "\n".join(lines)
