"""The files of ``cwstab compare --sensors``: one metrics table with a ``sensor_set`` column, one overlay figure.

``sensor_metrics.csv`` is ``metrics.csv`` (:mod:`cwstab.artifacts.metrics_csv`) with a first column ``sensor_set``;
``compare_sensors.png`` overlays the sets' constrained-MPC runs (wingtip displacement and motor torque, one row of
panels per scenario); ``compare_sensors.md`` holds the table, each set's settings and the figure. They are a set of
their own in the output directory (staging kind ``compare-sensors``), so they can sit beside a plain comparison's
files (``make compare``'s ``reports/compare``), where the report's sensors section reads them.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cwstab.artifacts.csvio import count_cell, csv_records, float_cell, fmt_number
from cwstab.artifacts.metrics_csv import COUNT_COLUMNS, MetricsRecord
from cwstab.compare.table import TextTable, md_table, metrics_table
from cwstab.config import Settings
from cwstab.controllers.registry import role_name
from cwstab.metrics import METRIC_COLUMNS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cwstab.compare.run import CompareResult

SENSOR_METRICS_FILE = "sensor_metrics.csv"
"""File name of the per-sensor-set metrics table."""
SENSOR_FIGURE = "compare_sensors.png"
"""File name of the overlay figure (constrained MPC, every set)."""
SENSOR_PAGE = "compare_sensors.md"
"""File name of the Markdown page."""
HEADER: tuple[str, ...] = ("sensor_set", "scenario", "controller", *METRIC_COLUMNS)
"""Columns of ``sensor_metrics.csv``, exactly."""
CON = role_name("proposed")
"""The controller the figure overlays (the constrained MPC)."""


@dataclass(frozen=True, eq=False)
class SensorComparison:
    """One comparison per sensor set, in the order asked."""

    names: tuple[str, ...]
    settings: tuple[Settings, ...]
    results: tuple[CompareResult, ...]

    def records(self) -> list[tuple[str, MetricsRecord]]:
        """``(sensor set, record)`` per run: the rows of ``sensor_metrics.csv``."""
        return [(n, rec) for n, res in zip(self.names, self.results, strict=True) for rec in res.records()]


def sensor_metrics_text(comp: SensorComparison) -> str:
    """``sensor_metrics.csv`` text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for name, rec in comp.records():
        w.writerow([name, rec.scenario, rec.controller, *(fmt_number(rec.values[c]) for c in METRIC_COLUMNS)])
    return buf.getvalue()


def read_sensor_metrics(path: Path) -> tuple[tuple[str, MetricsRecord], ...]:
    """Read ``sensor_metrics.csv`` (``sensor_set, scenario, controller`` and the settle and peak columns required;
    errors name file, row and column)."""
    need = ("sensor_set", "scenario", "controller", "settling_time_s", "peak_tip_m")
    out = []
    for row, rec in csv_records(path, need, "sensor-set metrics"):
        vals: dict[str, float] = {}
        for col in METRIC_COLUMNS:
            if rec.get(col) in (None, ""):
                continue
            cell = str(rec[col])
            vals[col] = count_cell(path, row, col, cell) if col in COUNT_COLUMNS else float_cell(path, row, col, cell)
        out.append((str(rec["sensor_set"]), MetricsRecord(str(rec["scenario"]), str(rec["controller"]), vals)))
    return tuple(out)


def sensor_table(comp: SensorComparison, short: bool = False) -> TextTable:
    """The metrics table of every set (:func:`cwstab.compare.table.metrics_table`) with a first column sensor set."""
    rows: list[tuple[str, ...]] = []
    headers: tuple[str, ...] = ()
    widths: tuple[float, ...] = ()
    for name, res in zip(comp.names, comp.results, strict=True):
        t = metrics_table(res.records(), sort=False, short=short)
        headers, widths = t.headers, t.widths or ()
        rows += [(name, *r) for r in t.rows]
    return TextTable(("sensor set", *headers), tuple(rows), (2.0, *widths))


def describe(settings: Settings) -> str:
    """A set's sensors and observer as one line (channels, rates, σ; the observer)."""
    from cwstab.config.sensors import resolved_imus

    Ts = settings.mpc.Ts
    parts = []
    for m in resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg):
        chans = [f"angle σ {math.degrees(m.angle_sigma):.3g}°" if c == "angle" else "" for c in m.channels]
        if "rate" in m.channels:
            chans[m.channels.index("rate")] = f"gyro σ {math.degrees(m.rate_sigma):.3g} °/s"
        parts.append(f"{m.prefix}: {', '.join(chans)} at {m.rate_hz:g} Hz")
    o = settings.observer
    obs = f"observer {o.method}, sensors = {o.sensors!r}"
    if o.method == "kalman":
        obs += f", Q = ({', '.join(f'{q:g}' for q in o.Q)}), R = {o.R:.3g} rad²"
    return "; ".join(parts) + f"; {obs}"


def sensor_figure(comp: SensorComparison) -> Figure | None:
    """The constrained MPC of every set overlaid: wingtip displacement and motor torque per scenario (None when the
    comparison did not run the constrained MPC)."""
    from cwstab.plotting import new_figure

    first = comp.results[0]
    if CON not in first.controllers:
        return None
    scen = first.scenarios
    fig = new_figure(1.9 * len(scen) + 0.6)
    axes = fig.subplots(len(scen), 2, squeeze=False)
    for i, sc in enumerate(scen):
        ax_tip, ax_tau = axes[i]
        for name, res in zip(comp.names, comp.results, strict=True):
            r = res.runs[(sc.name, CON)]
            ax_tip.plot(r.t, r.tip * 100.0, lw=1.0, label=name)
            ax_tau.plot(r.t, r.tau_applied, lw=0.7, label=name)
        ax_tip.set_title(f"{sc.name}: constrained MPC", fontsize=8, parse_math=False)
        ax_tip.set_ylabel("wingtip (cm)", fontsize=8)
        ax_tau.set_ylabel("torque (N·m)", fontsize=8)
        for ax in (ax_tip, ax_tau):
            ax.grid(True, lw=0.4, alpha=0.6)
            ax.tick_params(labelsize=7)
        if i == len(scen) - 1:
            ax_tip.set_xlabel("time (s)", fontsize=8)
            ax_tau.set_xlabel("time (s)", fontsize=8)
    axes[0][0].legend(fontsize=6, loc="best")
    return fig


def sensor_markdown(comp: SensorComparison, has_figure: bool) -> str:
    """``compare_sensors.md``: each set's settings, the table and the figure."""
    lines = ["# Controller comparison per sensor set", ""]
    lines += [f"- `{n}`: {describe(s)}" for n, s in zip(comp.names, comp.settings, strict=True)]
    lines += ["", *md_table(sensor_table(comp)), ""]
    if has_figure:
        lines += [f"![constrained MPC per sensor set]({SENSOR_FIGURE})", ""]
    return "\n".join(lines)


def write_sensor_outputs(comp: SensorComparison, out_dir: Path | str) -> list[Path]:
    """Write sensor_metrics.csv, compare_sensors.png and compare_sensors.md into ``out_dir`` (staged, kind
    ``compare-sensors``: a plain comparison's files there are left as they are). Returns the paths."""
    from cwstab.fileio import staged_dir
    from cwstab.plotting import save_figure

    out = Path(out_dir)
    names = [SENSOR_METRICS_FILE]
    with staged_dir(out, "compare-sensors") as stage:
        (stage / SENSOR_METRICS_FILE).write_text(sensor_metrics_text(comp), encoding="utf-8")
        fig = sensor_figure(comp)
        if fig is not None:
            save_figure(fig, stage / SENSOR_FIGURE)
            names.append(SENSOR_FIGURE)
        (stage / SENSOR_PAGE).write_text(sensor_markdown(comp, fig is not None), encoding="utf-8")
        names.append(SENSOR_PAGE)
    return [out / n for n in names]
