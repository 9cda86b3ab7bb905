"""Readers of ``cwstab compare``'s output files for the report: each error names file, row and column."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cwstab.compare import METRICS_HEADER, TRAJ_HEADER
from cwstab.errors import ReportError
from cwstab.torque_study import STUDY_HEADER
from cwstab.validate import FloatArray


@dataclass(frozen=True)
class MetricRow:
    """One row of ``metrics.csv`` (units in the names)."""

    scenario: str
    controller: str
    settling_time_s: float
    peak_tip_m: float
    iae_m_s: float
    rms_tip_m: float
    max_torque_Nm: float
    saturated_frac: float
    qp_fallbacks: int
    step_ms_median: float
    step_ms_p99: float


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One run of ``trajectories.csv`` (arrays of equal length)."""

    scenario: str
    controller: str
    t: FloatArray
    """Time, s."""
    tip: FloatArray
    """True wingtip displacement, m."""
    tau_applied: FloatArray
    """Torque acting on the wing, N·m."""
    tau_w: FloatArray
    """True wind torque, N·m."""
    tau_w_hat: FloatArray
    """Controller's wind-torque estimate, N·m (NaN for the PID)."""


@dataclass(frozen=True)
class StudyRow:
    """One row of ``torque_study.csv``: an MPC on the torque-limit scenario at one input weight."""

    scenario: str
    r_torque: float
    controller: str
    settling_time_s: float
    iae_m_s: float
    saturated_frac: float
    max_torque_Nm: float


def _float_cell(path: Path, row: int, col: str, v: str) -> float:
    try:
        return float(v)
    except ValueError:
        raise ReportError(f"{path}: row {row}: column {col}: expected a number, got {v!r}") from None


def _csv_records(path: Path, header: tuple[str, ...], what: str) -> list[tuple[int, dict[str, str]]]:
    """(row number, record) of a CSV that must have the columns ``header``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ReportError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in header if c not in (reader.fieldnames or [])]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(header)})")
    return list(enumerate(reader, start=2))


def read_metrics(path: Path) -> tuple[MetricRow, ...]:
    """Read ``metrics.csv`` (columns exactly as ``cwstab compare`` writes them)."""
    rows = []
    for i, rec in _csv_records(path, METRICS_HEADER, "metrics"):
        vals = {c: _float_cell(path, i, c, rec[c] or "") for c in METRICS_HEADER[2:]}
        fb = vals.pop("qp_fallbacks")
        if not (math.isfinite(fb) and fb == int(fb) and fb >= 0):
            raise ReportError(f"{path}: row {i}: column qp_fallbacks: expected a count, got {rec['qp_fallbacks']!r}")
        rows.append(MetricRow(scenario=rec["scenario"], controller=rec["controller"], qp_fallbacks=int(fb), **vals))
    if not rows:
        raise ReportError(f"{path}: no metric rows")
    return tuple(rows)


def read_study(path: Path) -> tuple[StudyRow, ...]:
    """Read ``torque_study.csv`` if it exists (an empty tuple otherwise)."""
    if not Path(path).exists():
        return ()
    rows = []
    for i, rec in _csv_records(path, STUDY_HEADER, "the torque study"):
        vals = {c: _float_cell(path, i, c, rec[c] or "") for c in STUDY_HEADER if c not in ("scenario", "controller")}
        rows.append(StudyRow(scenario=rec["scenario"], controller=rec["controller"], **vals))
    return tuple(rows)


def read_trajectories(path: Path) -> dict[tuple[str, str], Trajectory]:
    """Read ``trajectories.csv`` into one :class:`Trajectory` per (scenario, controller)."""
    try:
        df = pd.read_csv(path, dtype={"scenario": str, "controller": str}, keep_default_na=False)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read trajectories ({exc})") from None
    missing = [c for c in TRAJ_HEADER if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(TRAJ_HEADER)})")
    num = {}
    for c in ("time_s", "tip_m", "tau_applied_Nm", "tau_w_true_Nm", "tau_w_est_Nm"):
        raw = df[c].astype(str).str.strip()
        vals = pd.to_numeric(raw.replace("", "nan"), errors="coerce")
        bad = vals.isna() & ~raw.str.lower().isin(["", "nan"])
        if c != "tau_w_est_Nm":
            bad |= vals.isna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise ReportError(f"{path}: row {i + 2}: column {c}: expected a number, got {df[c].iloc[i]!r}")
        num[c] = vals.to_numpy(dtype=float)
    out: dict[tuple[str, str], Trajectory] = {}
    groups = df.groupby(["scenario", "controller"], sort=False).indices
    for (sc, ctrl), idx in groups.items():
        t = num["time_s"][idx]
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise ReportError(f"{path}: run {sc}/{ctrl}: time_s not strictly increasing")
        cols = (num[c][idx] for c in ("tip_m", "tau_applied_Nm", "tau_w_true_Nm", "tau_w_est_Nm"))
        out[(str(sc), str(ctrl))] = Trajectory(str(sc), str(ctrl), t, *cols)
    if not out:
        raise ReportError(f"{path}: no trajectory rows")
    return out
