"""Markdown page with figures for an identification (``cwstab identify --report DIR``).

Figures use matplotlib's object API on an Agg canvas (no pyplot state, never shown). Everything is
staged and moved into ``DIR`` only when complete.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cwstab.fileio import staged_dir
from cwstab.identify.result import IdentResult, Trace
from cwstab.identify.uncertainty import Z99, CorrTest

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SCALE = {"roll": (np.rad2deg(1.0), "roll, deg"), "torque": (1.0, "torque (N·m or N)")}


def _figure(tr: Trace, path: Path) -> None:
    trace_figure(tr).savefig(path, dpi=110)


def trace_figure(tr: Trace) -> Figure:
    """Measured against model, the residual and its autocorrelation for one log (a matplotlib Figure)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    k, label = SCALE[tr.quantity]
    e = tr.y - tr.yhat
    fig = Figure(figsize=(8, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(3, 1, height_ratios=(2, 1, 1))
    ax1.plot(tr.t, k * tr.y, lw=0.7, color="0.5", label="measured")
    ax1.plot(tr.t, k * tr.yhat, lw=1.2, color="C0", label="model")
    ax1.set_ylabel(label)
    ax1.set_title(f"{tr.name} ({tr.role})", parse_math=False)  # a "$" in a file name is not mathtext
    ax1.legend(loc="upper right")
    ax2.plot(tr.t, k * e, lw=0.6, color="C3")
    ax2.set_ylabel("residual")
    ax2.set_xlabel("time, s")
    lags = np.arange(1, min(26, e.size // 4))
    ec = e - e.mean()
    den = float(ec @ ec) or 1.0
    rho = [float(np.sum(ec[j:] * ec[: e.size - j])) / den for j in lags]
    bound = Z99 / np.sqrt(e.size)
    ax3.bar(lags, rho, color="C3", width=0.6)
    ax3.axhline(bound, color="k", ls="--", lw=0.8, label="99 % bound")
    ax3.axhline(-bound, color="k", ls="--", lw=0.8)
    ax3.set_xlabel("lag, samples")
    ax3.set_ylabel("residual autocorr.")
    ax3.legend(loc="upper right")
    return fig


def _test(t: CorrTest | None) -> str:
    if t is None:
        return "n/a"
    verdict = "pass" if t.passed else "FAIL"
    return f"{verdict} (stat {t.stat:.3g} vs {t.threshold:.3g}; max abs ρ {t.max_abs:.3f}, bound {t.bound99:.3f})"


def report_markdown(res: IdentResult, figures: dict[str, str]) -> str:
    """The Markdown text; ``figures`` maps log name + role to figure file names."""
    lines = [
        f"# Identification ({res.method})",
        "",
        "| parameter | value | std. error | 95 % interval | unit |",
        "|---|---|---|---|---|",
    ]
    for p in (*res.params, *res.extra):
        lines.append(f"| {p.name} | {p.value:.6g} | {p.stderr:.3g} | [{p.low:.6g}, {p.high:.6g}] | {p.unit} |")
    if any(p.boot_stderr is not None for p in res.params):
        lines += [
            "",
            f"Residual bootstrap ({res.settings.bootstrap} replicates):",
            "",
            "| parameter | std. error | 95 % interval (± 1.96 se) |",
            "|---|---|---|",
        ]
        for p in res.params:
            if p.boot_stderr is not None:
                lines.append(f"| {p.name} | {p.boot_stderr:.3g} | [{p.boot_low:.6g}, {p.boot_high:.6g}] |")
    if res.uncertainty:
        lines += [
            "",
            f"Intervals: **{res.uncertainty.get('method', '')}** covariance — {res.uncertainty.get('reason', '')}.",
        ]
    from cwstab.identify.noise_logs import noise_summary

    noise = noise_summary(res.noise)
    if noise:
        lines += ["", "## Sensor noise (model.toml [noise]; method: docs/identify.md)", ""]
        lines += [f"- {line.removeprefix('noise: ')}" for line in noise]
    lines += ["", "## Identifiability", ""]
    lines += [f"- **{k}**: {v}" for k, v in res.identifiability.items()]
    lines += [f"- {n}" for n in res.notes]
    lines += [
        "",
        "## Fit per log",
        "",
        "| log | role | fit on | fit % | RMS residual | whiteness | input independence |",
        "|---|---|---|---|---|---|---|",
    ]
    for f in res.fits:
        lines.append(
            f"| {f.name} | {f.role} | {f.quantity} | {f.fit_pct:.1f} | {f.rms_resid:.3g} | "
            f"{_test(f.whiteness)} | {_test(f.independence)} |"
        )
    lines += [
        "",
        (
            "Residual tests: autocorrelation (lags 1..M) and cross-correlation with the input (lags 0..M)"
            " against the 99 % bound 2.576/√N; pass when the portmanteau statistic (N·Σρ², or N·rᵀP⁻¹r"
            " for the input) is below its 99 % χ² quantile."
        ),
        "",
    ]
    for key, fname in figures.items():
        lines += [f"![{key}]({fname})", ""]
    return "\n".join(lines)


def write_report(res: IdentResult, out: Path | str) -> Path:
    """Write ``identify.md`` and one PNG per log into ``out``; returns the Markdown path."""
    out = Path(out)
    with staged_dir(out, "identify-report") as stage:
        figures: dict[str, str] = {}
        for i, tr in enumerate(res.traces):
            fname = f"identify_{i:02d}_{Path(tr.name).stem}.png"
            _figure(tr, stage / fname)
            figures[f"{tr.name} ({tr.role})"] = fname
        (stage / "identify.md").write_text(report_markdown(res, figures), encoding="utf-8")
    return out / "identify.md"
