"""``limit.csv`` and ``limit_trajectories.csv``: what ``cwstab limit`` writes and compare/report read.

``limit.csv`` has one row per (scenario, reaction time): ``scenario, reaction_s, settling_time_s,
peak_tip_m`` (``inf`` = no admissible torque settles it). ``limit_trajectories.csv`` holds the
least-settling and least-peak trajectories per edge window: ``time_s, scenario, reaction_s,
tip_settle_m, tau_settle_Nm, tip_peak_m, tau_peak_Nm``. With ``--causal-chatter``, ``causal_limit.csv`` has
one row per scenario: the causal (LTI) limit and the settings it was computed with (:data:`CAUSAL_COLUMNS`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

from cwstab.artifacts.csvio import csv_records
from cwstab.errors import ReportError
from cwstab.limit import LIMIT_COLUMNS, CausalLimit, LimitResult
from cwstab.limit.sensorsets import SensorSetTable

LIMIT_FILE = "limit.csv"
"""File name of the limit table."""
LIMIT_TRAJ_FILE = "limit_trajectories.csv"
"""File name of the limit trajectories."""
LIMIT_TRAJ_COLUMNS = (
    "time_s",
    "scenario",
    "reaction_s",
    "tip_settle_m",
    "tau_settle_Nm",
    "tip_peak_m",
    "tau_peak_Nm",
)
"""Columns of ``limit_trajectories.csv``, exactly."""
CAUSAL_FILE = "causal_limit.csv"
"""File name of the causal-limit table (``cwstab limit --causal-chatter``)."""
CAUSAL_COLUMNS = (
    "scenario",
    "chatter_cap_Nm",
    "noise_margin",
    "peak_factor",
    "n_taps",
    "settling_time_s",
    "chatter_Nm",
    "tip_noise_rms_m",
)
"""Columns of ``causal_limit.csv``, exactly."""
SENSOR_SETS_FILE = "causal_sensor_sets.csv"
"""File name of the causal limit per sensor set (``cwstab limit --causal-chatter N --sensor-sets``)."""
SENSOR_SETS_COLUMNS = (
    "scenario",
    "sensor_set",
    "channels",
    "chatter_cap_Nm",
    "noise_margin",
    "n_taps",
    "n_fast",
    "settling_time_s",
    "chatter_Nm",
    "tip_noise_rms_m",
)
"""Columns of ``causal_sensor_sets.csv``, exactly (``channels``: the lifted channels, space-separated)."""


def _fmt(v: float) -> str:
    if math.isinf(v):
        return "inf"
    return "nan" if math.isnan(v) else f"{v:.6g}"


def limit_csv(results: Sequence[LimitResult]) -> str:
    """``limit.csv`` text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(LIMIT_COLUMNS)
    for r in results:
        w.writerow([r.scenario, f"{r.reaction_s:g}", _fmt(r.settling_time_s), _fmt(r.peak_tip_m)])
    return buf.getvalue()


def limit_trajectories_csv(results: Sequence[LimitResult]) -> str:
    """``limit_trajectories.csv`` text (long format)."""
    buf = io.StringIO()
    buf.write(",".join(LIMIT_TRAJ_COLUMNS) + "\n")
    for r in results:
        for e in r.edges:
            for k in range(e.t.size):
                buf.write(
                    f"{e.t[k]:.3f},{r.scenario},{r.reaction_s:g},{e.tip_settle[k]:.9g},{e.tau_settle[k]:.9g},"
                    f"{e.tip_peak[k]:.9g},{e.tau_peak[k]:.9g}\n"
                )
    return buf.getvalue()


def read_limit_csv(path: Path | str) -> list[dict[str, str | float]]:
    """Rows of a ``limit.csv`` (numbers as floats); ReportError naming the file and row when malformed."""
    path = Path(path)
    rows: list[dict[str, str | float]] = []
    for i, raw in csv_records(path, LIMIT_COLUMNS, "the limit table"):
        try:
            rows.append(
                {
                    "scenario": raw["scenario"],
                    "reaction_s": float(raw["reaction_s"]),
                    "settling_time_s": float(raw["settling_time_s"]),
                    "peak_tip_m": float(raw["peak_tip_m"]),
                }
            )
        except (TypeError, ValueError):
            raise ReportError(f"{path}: row {i}: expected numbers in reaction_s, settling_time_s, peak_tip_m") from None
    return rows


def read_limit_trajectories(path: Path | str) -> dict[tuple[str, float], dict[str, list[float]]]:
    """``(scenario, reaction_s) -> {column: values}`` of a ``limit_trajectories.csv``."""
    path = Path(path)
    out: dict[tuple[str, float], dict[str, list[float]]] = {}
    for i, raw in csv_records(path, LIMIT_TRAJ_COLUMNS, "the limit trajectories"):
        try:
            key = (raw["scenario"], float(raw["reaction_s"]))
            cols = out.setdefault(key, {c: [] for c in LIMIT_TRAJ_COLUMNS if c not in ("scenario", "reaction_s")})
            for c in cols:
                cols[c].append(float(raw[c]))
        except (TypeError, ValueError):
            raise ReportError(f"{path}: row {i}: expected numbers") from None
    return out


def causal_csv(results: Sequence[CausalLimit]) -> str:
    """``causal_limit.csv`` text: one row per scenario (:data:`CAUSAL_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CAUSAL_COLUMNS)
    for r in results:
        w.writerow(
            [
                r.scenario,
                _fmt(r.chatter_cap_Nm),
                _fmt(r.noise_margin),
                _fmt(r.peak_factor),
                r.n_taps,
                _fmt(r.settling_time_s),
                _fmt(r.chatter_Nm),
                _fmt(r.tip_noise_rms_m),
            ]
        )
    return buf.getvalue()


def sensor_sets_csv(table: SensorSetTable) -> str:
    """``causal_sensor_sets.csv`` text: one row per (scenario, sensor set) (:data:`SENSOR_SETS_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SENSOR_SETS_COLUMNS)
    for sc in table.scenarios:
        for st in table.sets:
            r = table.limits[(sc, st.name)]
            w.writerow(
                [
                    sc,
                    st.name,
                    " ".join(r.channels) or "imu0.angle",
                    _fmt(r.chatter_cap_Nm),
                    _fmt(r.noise_margin),
                    r.n_taps,
                    table.n_fast,
                    _fmt(r.settling_time_s),
                    _fmt(r.chatter_Nm),
                    _fmt(r.tip_noise_rms_m),
                ]
            )
    return buf.getvalue()


def write_limit_dir(
    results: Sequence[LimitResult],
    markdown: str,
    out: Path | str,
    causal: Sequence[CausalLimit] = (),
    sensor_table: SensorSetTable | None = None,
) -> list[Path]:
    """Write limit.csv, limit_trajectories.csv, limit.md (and causal_limit.csv, causal_sensor_sets.csv) into
    ``out`` (staged)."""
    from cwstab.fileio import staged_dir

    out = Path(out)
    files = {LIMIT_FILE: limit_csv(results), LIMIT_TRAJ_FILE: limit_trajectories_csv(results), "limit.md": markdown}
    if causal:
        files[CAUSAL_FILE] = causal_csv(causal)
    if sensor_table is not None:
        files[SENSOR_SETS_FILE] = sensor_sets_csv(sensor_table)
    with staged_dir(out, "limit") as stage:
        for name, text in files.items():
            (stage / name).write_text(text, encoding="utf-8")
    return [out / n for n in files]
