"""``torque_study.csv``: the torque-limit study of a comparison (both MPCs at several input weights)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.csvio import csv_records, float_cell
from cwstab.fileio import atomic_write_text
from cwstab.torque_study import MPC_NAMES, TorqueStudy

FILE_NAME = "torque_study.csv"
HEADER = ("scenario", "r_torque", "controller", "settling_time_s", "iae_m_s", "saturated_frac", "max_torque_Nm")
"""Columns of ``torque_study.csv`` (written next to ``metrics.csv``)."""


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


def study_text(study: TorqueStudy) -> str:
    """``torque_study.csv`` text: one row per (r_torque, controller)."""
    lines = [",".join(HEADER)]
    for r in study.r_values:
        for c in MPC_NAMES:
            m = study.metrics[(r, c)]
            vals = (m.settling_time_s, m.iae_m_s, m.saturated_frac, m.max_torque_Nm)
            lines.append(",".join([study.scenario, f"{r:.9g}", c, *(f"{v:.9g}" for v in vals)]))
    return "\n".join(lines) + "\n"


def write_study(path: Path, study: TorqueStudy) -> Path:
    """Write ``torque_study.csv`` atomically; returns the path."""
    atomic_write_text(Path(path), study_text(study))
    return Path(path)


def read_study(path: Path) -> tuple[StudyRow, ...]:
    """Read ``torque_study.csv`` if it exists (an empty tuple otherwise)."""
    if not Path(path).exists():
        return ()
    rows = []
    for i, rec in csv_records(path, HEADER, "the torque study"):
        vals = {c: float_cell(path, i, c, rec[c] or "") for c in HEADER if c not in ("scenario", "controller")}
        rows.append(StudyRow(scenario=rec["scenario"], controller=rec["controller"], **vals))
    return tuple(rows)
