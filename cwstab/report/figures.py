"""The report's figures: the paper's figures recreated from ``trajectories.csv``, one figure for every other
scenario of the run (:func:`scenario_figure`; on a plant that is not the paper's wing, every scenario), the
stability map.

Built with :func:`cwstab.report.plots.new_figure` (Agg canvas, no pyplot state) and the same line
style per controller as the comparison figures; every axis carries its unit. The identify
report's own figures (measured vs model, residual tests) are copied, not redrawn.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from cwstab.artifacts.trajectories_csv import Trajectory
from cwstab.controllers.registry import controller_order
from cwstab.design.review import RobustnessGrid
from cwstab.plotting import new_figure, save_figure, style
from cwstab.report.assemble import PAPER_FIGURE_SCENARIOS, Report

FIG_DIR = "figures"
"""Sub-directory of the report directory that holds the figures."""


@dataclass(frozen=True)
class FigureRef:
    """A figure of the report: where it is (relative to the report) and its caption."""

    section: str
    """``"identification"``, ``"design"``, ``"comparison"`` or ``"sensors"``."""
    file: str
    """Path relative to the report directory (POSIX separators)."""
    caption: str


def _runs(report: Report, scenario: str) -> list[Trajectory]:
    """The runs of ``scenario``: registered controllers in registry order, then any other (kept, not dropped)."""
    tr = report.compare.trajectories
    return [tr[(scenario, c)] for c in controller_order([c for s, c in tr if s == scenario])]


def _edges(ax: object, edges: tuple[float, ...]) -> None:
    for e in edges:
        ax.axvline(e, color="0.8", lw=0.8, zorder=-1)  # type: ignore[attr-defined]


def _finish(fig: Figure, xlabel: str = "time (s)") -> Figure:
    for ax in fig.axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.tick_params(labelsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    fig.axes[-1].set_xlabel(xlabel, fontsize=9)
    return fig


def tip_figure(runs: list[Trajectory], edges: tuple[float, ...]) -> Figure:
    """Wingtip displacement of each controller (the paper's Figs. 8–11)."""
    fig = new_figure(2.6)
    ax = fig.subplots()
    for r in runs:
        ax.plot(r.t, r.tip * 100.0, lw=1.1, **style(r.controller))
    ax.axhline(0.0, color="0.5", lw=0.6)
    _edges(ax, edges)
    ax.set_ylabel("wingtip displacement (cm)", fontsize=9)
    return _finish(fig)


def torque_figure(runs: list[Trajectory], edges: tuple[float, ...], tau_max: float) -> Figure:
    """Motor torque applied to the wing by each controller, with the ±τmax limits (the paper's Fig. 10)."""
    fig = new_figure(2.6)
    ax = fig.subplots()
    for r in runs:
        ax.plot(r.t, r.tau_applied, lw=1.0, **style(r.controller))
    for sign in (-1.0, 1.0):
        ax.axhline(sign * tau_max, color="tab:red", lw=0.8, ls=":", label="±τmax" if sign > 0 else None)
    _edges(ax, edges)
    ax.set_ylabel("motor torque (N·m)", fontsize=9)
    return _finish(fig)


def wind_figure(runs: list[Trajectory], edges: tuple[float, ...]) -> Figure:
    """True wind torque and the MPC observers' estimates (the paper's Figs. 4 and 7)."""
    fig = new_figure(2.6)
    ax = fig.subplots()
    if runs:
        ax.plot(runs[0].t, runs[0].tau_w, color="black", lw=1.4, label="true wind torque", zorder=3)
    for r in runs:
        if np.any(np.isfinite(r.tau_w_hat)):
            st = style(r.controller)
            st["label"] = f"estimate, {st.get('label', r.controller)}"
            ax.plot(r.t, r.tau_w_hat, lw=0.9, alpha=0.85, **st)
    _edges(ax, edges)
    ax.set_ylabel("wind torque (N·m)", fontsize=9)
    return _finish(fig)


def scenario_figure(runs: list[Trajectory], edges: tuple[float, ...], tau_max: float) -> Figure:
    """One scenario on three panels: wingtip displacement, motor torque with ±τmax, true vs estimated τw."""
    fig = new_figure(5.4)
    ax_tip, ax_tq, ax_w = fig.subplots(3, 1, sharex=True)
    for r in runs:
        st = style(r.controller)
        ax_tip.plot(r.t, r.tip * 100.0, lw=1.1, **st)
        ax_tq.plot(r.t, r.tau_applied, lw=1.0, **{**st, "label": None})
        if np.any(np.isfinite(r.tau_w_hat)):
            ax_w.plot(r.t, r.tau_w_hat, lw=0.9, alpha=0.85, **{**st, "label": None})
    if runs:
        ax_w.plot(runs[0].t, runs[0].tau_w, color="black", lw=1.4, label="true wind torque", zorder=3)
    ax_tip.axhline(0.0, color="0.5", lw=0.6)
    for sign in (-1.0, 1.0):
        ax_tq.axhline(sign * tau_max, color="tab:red", lw=0.8, ls=":", label="±τmax" if sign > 0 else None)
    for ax in (ax_tip, ax_tq, ax_w):
        _edges(ax, edges)
    ax_tip.set_ylabel("wingtip (cm)", fontsize=9)
    ax_tq.set_ylabel("motor torque (N·m)", fontsize=9)
    ax_w.set_ylabel("wind torque (N·m)", fontsize=9)
    return _finish(fig)


def stability_map(grid: RobustnessGrid) -> Figure:
    """Worst spectral radius of the closed loop over the ±30 % grid: J × K (worst over B, Td), B × Td offset."""
    fig = new_figure(3.2)
    ax_jk, ax_bt = fig.subplots(1, 2)
    jk = grid.radius.max(axis=(2, 3))
    bt = grid.radius.max(axis=(0, 1))
    vmax = max(1.05, float(grid.radius.max()))
    vmin = min(0.95, float(grid.radius.min()))
    norm = TwoSlopeNorm(vmin=vmin, vcenter=1.0, vmax=vmax)
    panels = (
        (ax_jk, jk.T, grid.J_factors, grid.K_factors, "J / J_nominal (–)", "K / K_nominal (–)", "worst over B, Td"),
        (ax_bt, bt.T, grid.B_factors, grid.Td_offsets, "B / B_nominal (–)", "Td offset (samples)", "worst over J, K"),
    )
    im = None
    for ax, data, xs, ys, xl, yl, title in panels:
        im = ax.imshow(data, origin="lower", cmap="RdYlGn_r", norm=norm, aspect="auto")
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], fontsize=7)
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
        ax.set_xlabel(xl, fontsize=8)
        ax.set_ylabel(yl, fontsize=8)
        ax.set_title(title, fontsize=8)
        for (i, j), v in np.ndenumerate(data):
            ax.text(j, i, f"{v:.3f}", ha="center", va="center", fontsize=5.5, color="black")
    if im is not None:
        cb = fig.colorbar(im, ax=[ax_jk, ax_bt], shrink=0.9)
        cb.set_label("closed-loop spectral radius (–); ≥ 1 unstable", fontsize=8)
        cb.ax.tick_params(labelsize=7)
    return fig


def render_figures(report: Report, out_dir: Path) -> tuple[FigureRef, ...]:
    """Write every figure of the report under ``out_dir/figures`` and return their references."""
    fdir = Path(out_dir) / FIG_DIR
    fdir.mkdir(parents=True, exist_ok=True)
    refs: list[FigureRef] = []

    def save(fig: Figure, name: str, section: str, caption: str) -> None:
        save_figure(fig, fdir / name)
        refs.append(FigureRef(section, f"{FIG_DIR}/{name}", caption))

    for src, caption in report.ident.figures:
        name = src.name if src.name.startswith("identify") else f"identify_{src.name}"
        shutil.copyfile(src, fdir / name)
        refs.append(FigureRef("identification", f"{FIG_DIR}/{name}", caption))
    if report.design.grid is not None:
        save(
            stability_map(report.design.grid),
            "stability_map.png",
            "design",
            "Stability map: spectral radius of the closed loop (plant, delay, observer, unconstrained MPC) "
            "with the controller designed at nominal on the plants of the review grid "
            f"({report.design.grid.span_text()}); green < 1 is stable.",
        )
    if report.sensors is not None and report.sensors.figure is not None:  # compare --sensors' overlay, copied
        shutil.copyfile(report.sensors.figure, fdir / "sensors_compare.png")
        refs.append(
            FigureRef(
                "sensors",
                f"{FIG_DIR}/sensors_compare.png",
                "The constrained MPC through each sensor set (cwstab compare --sensors): wingtip and torque.",
            )
        )
    edges: Mapping[str, tuple[float, ...]] = report.compare.edges
    for sc in PAPER_FIGURE_SCENARIOS if report.paper_wing else ():  # the paper's figures, one quantity each
        runs = _runs(report, sc)
        if not runs:
            continue
        e = edges.get(sc, ())
        save(tip_figure(runs, e), f"{sc}_tip.png", "comparison", f"{sc}: wingtip displacement.")
        save(
            torque_figure(runs, e, report.tau_max_Nm),
            f"{sc}_torque.png",
            "comparison",
            f"{sc}: motor torque applied to the wing (±{report.tau_max_Nm:g} N·m limits dotted).",
        )
        save(wind_figure(runs, e), f"{sc}_wind.png", "comparison", f"{sc}: true vs estimated wind torque.")
    run_order = list(dict.fromkeys(s for s, _c in report.compare.trajectories))
    for sc in run_order:  # every scenario of the run gets its figure
        runs = _runs(report, sc)
        e = edges.get(sc, ())
        if sc not in PAPER_FIGURE_SCENARIOS or not report.paper_wing:
            save(
                scenario_figure(runs, e, report.tau_max_Nm),
                f"scenario_{sc}.png",
                "comparison",
                f"{sc}: wingtip displacement, motor torque (±{report.tau_max_Nm:g} N·m limits dotted) and true vs "
                "estimated wind torque.",
            )
    return tuple(refs)
