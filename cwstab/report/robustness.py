"""The report's robustness section, from a ``cwstab sweep`` directory (``cwstab report --sweep DIR``).

It states how the ensemble was drawn, the per-scenario × controller summary of ``summary.csv`` (settling
percentiles, peaks, saturation, unstable and not-settled fractions with their Wilson 95 % intervals), one
sentence per controller on instability, and the settling-time CDFs (copied next to the report). The same
:class:`Robustness` is rendered in report.md (:func:`robustness_markdown`) and report.pdf (``render_pdf``).
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.sweep import read_sweep
from cwstab.compare.table import TextTable, md_table
from cwstab.report.figures import FigureRef

TITLE = "Robustness (Monte Carlo sweep)"


@dataclass(frozen=True)
class Robustness:
    """The section's content."""

    intro: str
    table: TextTable
    notes: tuple[str, ...]
    figures: tuple[FigureRef, ...]


def _f(v: float) -> str:
    if math.isnan(v):
        return "—"
    return "not settled" if math.isinf(v) else f"{v:.3g}"


def _pct(v: float, lo: float, hi: float, digits: int) -> str:
    if math.isnan(v):
        return "not evaluated"
    return f"{100 * v:.{digits}f} % [{100 * lo:.{digits}f}, {100 * hi:.{digits}f}]"


def read_robustness(sweep_dir: Path, stage: Path, shown_as: Path | None = None) -> Robustness:
    """Read the sweep directory; copy its CDF figures into ``stage/figures/``; the text names it as ``shown_as``
    (default: ``sweep_dir``)."""
    data = read_sweep(sweep_dir)
    m = data.meta
    intro = (
        f"{m['samples']} plants drawn from {m['source']}, IMU noise σ = {m['imu_sigma_deg']:g}° with a seed per "
        f"sample, scenarios {', '.join(m['scenarios'])}; plant {m['plant']}; {m['steps']:,} closed-loop steps in "
        f"{m['seconds']:.1f} s on {m['where']} (cwstab sweep, {shown_as or sweep_dir}). Unstable = the linear "
        "closed loop of the controller on that plant has a pole on or outside the unit circle; not settled = "
        "infinite settling time (under turbulence the rule). Intervals: Wilson 95 %."
    )
    heads: tuple[str, ...] = ("scenario", "controller", "runs", "settle p50 / p95 / max (s)", "peak p95 (m)")
    heads += ("saturated", "unstable [95 % CI]", "not settled [95 % CI]")
    rows = []
    s = data.summary
    for r in s.itertuples(index=False):
        settle = " / ".join(_f(float(getattr(r, f"settle_{q}_s"))) for q in ("p50", "p95", "max"))
        rows.append(
            (
                str(r.scenario),
                str(r.controller),
                str(r.runs),
                settle,
                _f(float(r.peak_p95_m)),
                f"{100 * r.saturated_mean:.2f} %",
                _pct(float(r.unstable_frac), float(r.unstable_lo95), float(r.unstable_hi95), 2),
                _pct(float(r.not_settled_frac), float(r.not_settled_lo95), float(r.not_settled_hi95), 1),
            )
        )
    table = TextTable(heads, tuple(rows), (1.3, 1.5, 0.6, 1.6, 0.9, 0.9, 1.6, 1.6))
    notes = []
    for ctl in dict.fromkeys(s["controller"]):
        g = s[s["controller"] == ctl].iloc[0]
        unstable = _pct(float(g.unstable_frac), float(g.unstable_lo95), float(g.unstable_hi95), 2)
        notes.append(f"{ctl}: unstable on {unstable} of the plants.")
    figdir = stage / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    figs = []
    for sc in m["scenarios"]:
        src = Path(sweep_dir) / f"cdf_settle_{sc}.png"
        if src.is_file():
            name = f"sweep_cdf_settle_{sc}.png"
            shutil.copyfile(src, figdir / name)
            figs.append(FigureRef("robustness", f"figures/{name}", f"Settling-time CDF over the ensemble, {sc}"))
    return Robustness(intro, table, tuple(notes), tuple(figs))


def robustness_markdown(sec: Robustness) -> str:
    """The section in Markdown."""
    lines = [f"## {TITLE}", "", sec.intro, "", *md_table(sec.table), "", *(f"- {n}" for n in sec.notes), ""]
    for f in sec.figures:
        lines += [f"![{f.caption}]({f.file})", ""]
    return "\n".join(lines)


def robustness_section(sweep_dir: Path, stage: Path) -> str:
    """Markdown of the section (figures copied into ``stage/figures/``)."""
    return robustness_markdown(read_robustness(sweep_dir, stage))
