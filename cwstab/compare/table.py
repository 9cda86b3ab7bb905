"""The metrics table, built once: the same headers and cells for ``compare.md``, the CLI and the report.

Rows are :class:`~cwstab.artifacts.metrics_csv.MetricsRecord` (from a run or read back from
``metrics.csv``), ordered by scenario (the built-in order, then others) and controller (the
registry's order, then names that are not registered — kept, never dropped). A count column of
``metrics.csv`` this table does not name (e.g. one added to :class:`cwstab.metrics.Metrics`) gets
a column of its own, so a new counter shows up without an edit here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from cwstab.artifacts.metrics_csv import COUNT_COLUMNS, MetricsRecord
from cwstab.controllers.registry import controller_order
from cwstab.limit import ratio_text
from cwstab.metrics import IMU_COLUMNS
from cwstab.simulate.plant_scenarios import PLANT_SET
from cwstab.simulate.scenarios import BUILTIN_TABLES

SCENARIO_ORDER: tuple[str, ...] = (*BUILTIN_TABLES, *PLANT_SET)
"""The built-in scenarios (the wing's, then another plant's τmax-relative set), in the order tables show them."""


def fmt(v: float | None, digits: int = 4) -> str:
    """A number for a table: ``—`` for missing, ``not settled`` for +inf."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if math.isinf(v):
        return "not settled" if v > 0 else "-inf"
    return f"{v:.{digits}g}"


def _g3(v: float) -> str:
    return fmt(v, 3)


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _ms(v: float) -> str:
    return f"{v:.3f}"


def _count(v: float) -> str:
    return str(int(v))


@dataclass(frozen=True)
class Column:
    """One column of the metrics table: the ``metrics.csv`` column it shows, its header, its cell format."""

    key: str
    header: str
    cell: Callable[[float], str]
    width: float = 1.0
    """Relative width in the PDF."""
    short: str = ""
    """Header in a terminal (the header when empty)."""


COLUMNS: tuple[Column, ...] = (
    Column("settling_time_s", "settling (s)", _g3, 1.2, short="settle s"),
    Column("peak_tip_m", "peak tip (m)", _g3, 1.1, short="peak m"),
    Column("iae_m_s", "IAE (m·s)", _g3, short="IAE m·s"),
    Column("rms_tip_m", "RMS tip (m)", _g3, short="RMS m"),
    Column("max_torque_Nm", "max |τ| (N·m)", _g3, 1.1, short="max|τ| N·m"),
    Column("saturated_frac", "saturated", _pct, 1.1, short="sat"),
    Column("qp_fallbacks", "QP fallbacks", _count, short="QP fb"),
    Column("step_ms_median", "step median (ms)", _ms, 1.1, short="ms med"),
    Column("step_ms_p99", "step p99 (ms)", _ms, short="ms p99"),
)
"""The metric columns shown, in order (after scenario and controller)."""


def columns(records: Iterable[MetricsRecord] = ()) -> tuple[Column, ...]:
    """:data:`COLUMNS` plus a column for each count of ``metrics.csv`` not named there."""
    named = {c.key for c in COLUMNS}
    extra = sorted(c for c in COUNT_COLUMNS if c not in named)
    recs = list(records)  # the two-IMU counts only when a row has them (cells "—" on the rows without)
    extra += [c for c in IMU_COLUMNS if any(c in r.values for r in recs)]
    return COLUMNS + tuple(Column(c, c.replace("_", " "), _count) for c in extra)


def ordered(records: Iterable[MetricsRecord]) -> list[MetricsRecord]:
    """Records by scenario (built-in order first) and controller (registry order first, then the rest)."""
    recs = list(records)
    order = controller_order([r.controller for r in recs])

    def key(m: MetricsRecord) -> tuple[int, str, int]:
        s = SCENARIO_ORDER.index(m.scenario) if m.scenario in SCENARIO_ORDER else len(SCENARIO_ORDER)
        return (s, m.scenario, order.index(m.controller))

    return sorted(recs, key=key)


@dataclass(frozen=True)
class TextTable:
    """A table as text cells; ``widths`` are relative column widths for the PDF."""

    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    widths: tuple[float, ...] | None = None


def md_table(t: TextTable) -> list[str]:
    """Markdown lines of a table (``|`` and newlines in a cell escaped)."""

    def cell(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in t.headers) + " |", "|" + "---|" * len(t.headers)]
    return lines + ["| " + " | ".join(cell(c) for c in row) + " |" for row in t.rows]


def metrics_table(
    records: Iterable[MetricsRecord],
    sort: bool = True,
    short: bool = False,
    ratios: Mapping[tuple[str, str], tuple[float, float]] | None = None,
) -> TextTable:
    """The table of ``records`` (sorted as :func:`ordered` unless ``sort`` is False; terminal headers if ``short``);
    with ``ratios`` ((scenario, controller) → settle and peak over the limit, cwstab.limit) two more columns."""
    recs = ordered(records) if sort else list(records)
    cols = columns(recs)
    rows = tuple(
        (r.scenario, r.controller, *(c.cell(r.values[c.key]) if c.key in r.values else "—" for c in cols)) for r in recs
    )
    headers = ("scenario", "controller", *((c.short or c.header) if short else c.header for c in cols))
    widths = (2.1, 2.3, *(c.width for c in cols))
    if ratios:  # settle / limit and peak / limit after the settle and peak columns
        nan2 = (math.nan, math.nan)
        cells = [tuple(ratio_text(v) for v in ratios.get((r.scenario, r.controller), nan2)) for r in recs]
        rows = tuple((*row[:4], *c, *row[4:]) for row, c in zip(rows, cells, strict=True))
        headers = (
            *headers[:4],
            *(("settle×lim", "peak×lim") if short else ("settle / limit", "peak / limit")),
            *headers[4:],
        )
        widths = (*widths[:4], 1.1, 1.1, *widths[4:])
    return TextTable(headers, rows, widths)
