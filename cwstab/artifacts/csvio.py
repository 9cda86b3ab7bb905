"""Shared helpers of the CSV formats: number formatting and records whose errors name file, row and column."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from cwstab.errors import ReportError


def fmt_number(v: object) -> str:
    """A cell: floats with 6 significant digits, ``nan``/``inf``/``-inf`` spelled out, others as ``str``."""
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.6g}"
    return str(v)


def float_cell(path: Path, row: int, col: str, v: str) -> float:
    """``v`` as a float, or a ReportError naming file, row and column."""
    try:
        return float(v)
    except ValueError:
        raise ReportError(f"{path}: row {row}: column {col}: expected a number, got {v!r}") from None


def count_cell(path: Path, row: int, col: str, v: str) -> int:
    """``v`` as a non-negative whole count, or a ReportError naming file, row and column."""
    x = float_cell(path, row, col, v)
    if not (math.isfinite(x) and x == int(x) and x >= 0):
        raise ReportError(f"{path}: row {row}: column {col}: expected a count, got {v!r}")
    return int(x)


def csv_records(path: Path, header: tuple[str, ...], what: str) -> list[tuple[int, dict[str, str]]]:
    """(row number, record) of a CSV that must have the columns ``header``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read {what} ({getattr(exc, 'strerror', None) or exc})") from None
    reader = csv.DictReader(text.splitlines())
    missing = [c for c in header if c not in (reader.fieldnames or [])]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(header)})")
    return list(enumerate(reader, start=2))
