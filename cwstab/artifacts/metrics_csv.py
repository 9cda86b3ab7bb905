"""``metrics.csv``: one row per (scenario, controller) of a comparison, the columns of :class:`cwstab.metrics.Metrics`.

The columns are ``scenario, controller`` and then :data:`cwstab.metrics.METRIC_COLUMNS` — the
scalar fields of :class:`~cwstab.metrics.Metrics` that the CSV carries, in that order — so a metric
added there (with its field) appears in the file, is read back and reaches the report without a
change here. A column whose field is an ``int`` is a count (written and read as a whole number).
When a row ran the two-IMU estimator, :data:`cwstab.metrics.IMU_COLUMNS` follow (counts; empty cells on the
rows without it); a file without them is byte for byte what it was before those columns existed.
"""

from __future__ import annotations

import csv
import io
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.csvio import count_cell, csv_records, float_cell, fmt_number
from cwstab.errors import ReportError
from cwstab.fileio import atomic_write_text
from cwstab.metrics import IMU_COLUMNS, METRIC_COLUMNS, Metrics

FILE_NAME = "metrics.csv"
HEADER: tuple[str, ...] = ("scenario", "controller", *METRIC_COLUMNS)
"""Columns of ``metrics.csv``, exactly."""
COUNT_COLUMNS: frozenset[str] = frozenset(
    c for c, t in typing.get_type_hints(Metrics).items() if t is int and c in METRIC_COLUMNS
)
"""The columns that are counts (``int`` fields of Metrics)."""


@dataclass(frozen=True)
class MetricsRecord:
    """One row of ``metrics.csv``: ``record.<column>`` gives every metric column (units in the names).

    Attributes
    ----------
    scenario, controller : str
        The run.
    values : mapping column → float (int for the count columns)
        Every metric column of the file.
    """

    scenario: str
    controller: str
    values: Mapping[str, float]

    def __getattr__(self, name: str) -> float:
        # only reached for names that are not fields: the metric columns
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(f"metrics.csv has no column {name!r}") from None

    @classmethod
    def from_metrics(cls, scenario: str, controller: str, m: Metrics) -> MetricsRecord:
        """The record of a computed :class:`Metrics`."""
        vals = {c: getattr(m, c) for c in METRIC_COLUMNS}
        vals.update({c: getattr(m, c) for c in IMU_COLUMNS if getattr(m, c) is not None})
        return cls(scenario, controller, vals)


def metrics_text(rows: Iterable[tuple[str, str, Metrics]]) -> str:
    """``metrics.csv`` text of ``(scenario, controller, Metrics)`` rows, in the order given."""
    rows = list(rows)
    extra = [c for c in IMU_COLUMNS if any(getattr(m, c) is not None for _, _, m in rows)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow((*HEADER, *extra))
    for sc, c, m in rows:
        cells = [fmt_number(getattr(m, col)) for col in METRIC_COLUMNS]
        cells += ["" if getattr(m, col) is None else fmt_number(getattr(m, col)) for col in extra]
        w.writerow([sc, c, *cells])
    return buf.getvalue()


def write_metrics(path: Path, rows: Iterable[tuple[str, str, Metrics]]) -> Path:
    """Write ``metrics.csv`` atomically; returns the path."""
    atomic_write_text(Path(path), metrics_text(rows))
    return Path(path)


def read_metrics(path: Path) -> tuple[MetricsRecord, ...]:
    """Read ``metrics.csv`` (every column of :data:`HEADER` required; errors name file, row and column)."""
    rows = []
    for i, rec in csv_records(path, HEADER, "metrics"):
        vals: dict[str, float] = {}
        for c in METRIC_COLUMNS:
            cell = rec[c] or ""
            vals[c] = count_cell(path, i, c, cell) if c in COUNT_COLUMNS else float_cell(path, i, c, cell)
        for c in IMU_COLUMNS:  # optional: present when a row ran the two-IMU estimator
            cell = rec.get(c) or ""
            if cell:
                vals[c] = count_cell(path, i, c, cell)
        rows.append(MetricsRecord(rec["scenario"], rec["controller"], vals))
    if not rows:
        raise ReportError(f"{path}: no metric rows")
    return tuple(rows)
