"""Figures of a sweep: settling-time CDF per controller, settling time against each sampled parameter, worst run."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from cwstab.plotting import compare_figure, new_figure, style

UNITS = {"J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad", "Td": "s"}


def _label(name: str) -> str:
    return str(style(name).get("label", name))


def cdf_figure(g: pd.DataFrame, scenario: str) -> Figure:
    """Empirical CDF of the settling time, one line per controller; runs that did not settle stay below 1."""
    fig = new_figure(3.4)
    ax = fig.subplots()
    finite_max = 1.0
    for name, gc in g.groupby("controller", sort=False):
        s = np.sort(gc["settling_time_s"].to_numpy(dtype=float))
        n = s.size
        fin = s[np.isfinite(s)]
        if fin.size:
            finite_max = max(finite_max, float(fin.max()))
        y = np.arange(1, fin.size + 1) / max(n, 1)
        st = {k: v for k, v in style(str(name)).items() if k in ("color", "linestyle")}
        ns = 100.0 * (n - fin.size) / max(n, 1)
        ax.step(fin, y, where="post", label=f"{_label(str(name))} (not settled {ns:.1f} %)", **st)
    ax.set_xlim(0.0, finite_max * 1.05)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("settling time (s)")
    ax.set_ylabel("fraction of samples")
    ax.set_title(f"{scenario}: settling time over the ensemble", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def params_figure(g: pd.DataFrame, scenario: str, spread: list[str]) -> Figure | None:
    """Settling time against each sampled parameter (not settled drawn at the top edge); None if nothing spread."""
    if not spread:
        return None
    fig = new_figure(2.3 * math.ceil(len(spread) / 2) + 0.4)
    axes = np.atleast_1d(fig.subplots(math.ceil(len(spread) / 2), min(2, len(spread)), squeeze=False)).ravel()
    s_all = g["settling_time_s"].to_numpy(dtype=float)
    fin = s_all[np.isfinite(s_all)]
    top = float(fin.max()) * 1.08 if fin.size else 1.0
    for ax, p in zip(axes, spread, strict=False):
        for name, gc in g.groupby("controller", sort=False):
            s = gc["settling_time_s"].to_numpy(dtype=float)
            s = np.where(np.isinf(s), top, s)
            color = style(str(name)).get("color")
            ax.scatter(gc[p], s, s=4, alpha=0.5, color=color, label=_label(str(name)))
        ax.set_xlabel(f"{p} ({UNITS[p]})")
        ax.set_ylabel("settling (s)")
        ax.axhline(top, color="0.6", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
    for ax in axes[len(spread) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=6, markerscale=2)
    fig.suptitle(f"{scenario}: settling time against the sampled parameters (top line: not settled)", fontsize=9)
    return fig


def rerun_worst(result: Any, worst: pd.DataFrame) -> dict[str, Any]:
    """Re-simulate each worst row with the single-run simulator from its rerun file: controller → SimResult."""
    import tomllib

    from cwstab.compare.run import run_compare
    from cwstab.config import settings_from_mapping
    from cwstab.model import model_from_mapping

    runs: dict[str, Any] = {}
    for r in worst.itertuples(index=False):
        doc = tomllib.loads(str(r.rerun_toml))
        settings = settings_from_mapping(doc)
        plant = model_from_mapping(doc["model"], "rerun")
        cr = run_compare(result.run.spec.model, settings, [r.scenario], [r.controller], plant_model=plant, workers=1)
        runs[str(r.controller)] = cr.runs[(str(r.scenario), str(r.controller))]
    return runs


def worst_figure(result: Any, worst: pd.DataFrame, scenario: str) -> Figure | None:
    """The worst run of each controller (each its own sample), re-simulated from its rerun file."""
    if worst.empty:
        return None
    runs = rerun_worst(result, worst)
    samples = ", ".join(f"{c}: sample {int(s)}" for c, s in zip(worst["controller"], worst["sample"], strict=True))
    return compare_figure(runs, title=f"{scenario}, worst run per controller ({samples})")
