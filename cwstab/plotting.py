"""Figure basics shared by the comparison and the report (matplotlib, Agg canvas only; never ``plt.show``).

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot global state), sized
to be readable at ~16 cm width, every axis labelled with its unit. The line style of each
controller comes from :data:`cwstab.controllers.registry.CONTROLLERS`; a name that is not
registered is drawn with matplotlib's next colour and its name as the label (never dropped).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cwstab.controllers.registry import controller_spec
from cwstab.simulate.closed_loop import SimResult

WIDTH_IN = 6.3
"""Figure width, inches (16 cm)."""


def style(name: str) -> dict[str, Any]:
    """Matplotlib keyword arguments (color, linestyle, label) of controller ``name``."""
    spec = controller_spec(name)
    if spec is None:
        return {"label": name}
    return {"color": spec.color, "linestyle": spec.linestyle, "label": spec.label}


def new_figure(height_in: float) -> Figure:
    """A figure of the standard width with an Agg canvas attached."""
    fig = Figure(figsize=(WIDTH_IN, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def compare_figure(runs: Mapping[str, SimResult], title: str = "") -> Figure:
    """Wingtip displacement, motor torque and wind torque (true vs estimated) of one scenario.

    Parameters
    ----------
    runs : mapping controller name → SimResult
        Runs of the same scenario.
    title : str
        Figure title (e.g. the scenario name and description).
    """
    fig = new_figure(7.2)
    ax_tip, ax_tau, ax_w = fig.subplots(3, 1, sharex=True)
    tau_max = 0.0
    first: SimResult | None = None
    for name, r in runs.items():
        st = style(name)
        first = first or r
        tau_max = max(tau_max, r.tau_max)
        ax_tip.plot(r.t, r.tip * 100.0, lw=1.2, **st)
        ax_tau.plot(r.t, r.tau_applied, lw=0.8, alpha=0.9, **st)
        if np.any(np.isfinite(r.tau_w_hat)):
            st_w = dict(st, label=f"estimate, {st.get('label', name)}")
            ax_w.plot(r.t, r.tau_w_hat, lw=1.0, **st_w)
    if first is not None:
        ax_w.plot(first.t, first.tau_w, color="black", lw=1.4, label="true wind torque", zorder=0)
        for e in first.edges:
            for ax in (ax_tip, ax_tau, ax_w):
                ax.axvline(float(e), color="0.8", lw=0.8, zorder=-1)
    if tau_max > 0:
        for sign in (-1.0, 1.0):
            ax_tau.axhline(sign * tau_max, color="tab:red", lw=0.8, ls=":")
        ax_tau.text(
            0.995, tau_max, f"±τmax = {tau_max:g} N·m", transform=ax_tau.get_yaxis_transform(),
            ha="right", va="bottom", fontsize=7, color="tab:red",
        )  # fmt: skip
    ax_tip.axhline(0.0, color="0.5", lw=0.6)
    ax_tip.set_ylabel("wingtip displacement (cm)")
    ax_tau.set_ylabel("motor torque applied (N·m)")
    ax_tau.set_ylim(-1.15 * tau_max if tau_max > 0 else None, 1.15 * tau_max if tau_max > 0 else None)
    ax_w.set_ylabel("wind torque (N·m)")
    ax_w.set_xlabel("time (s)")
    for ax in (ax_tip, ax_tau, ax_w):
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.tick_params(labelsize=8)
    ax_tip.legend(fontsize=7, loc="best")  # the torque panel uses the same styles
    ax_w.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=9, parse_math=False)  # user text (scenario descriptions): no mathtext
    return fig


def save_figure(fig: Figure, path: Path, dpi: int = 150) -> Path:
    """Write ``fig`` as a PNG (no timestamp metadata) and return the path."""
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    return path
