"""PDF tables: column widths that keep every header word whole (no "rejecte d sample s")."""

from __future__ import annotations

import io
import re

import pytest
from pypdf import PdfReader

from cwstab.artifacts.metrics_csv import MetricsRecord
from cwstab.compare.table import TextTable, metrics_table
from cwstab.controllers.registry import CONTROLLER_NAMES
from cwstab.metrics import METRIC_COLUMNS
from cwstab.report.pdf import FONT, MIN_TABLE_PT, TEXT_W_MM, _Doc, _table, table_layout
from cwstab.simulate.scenarios import BUILTIN_TABLES

VALUES = {
    "settling_time_s": 3.6,
    "peak_tip_m": 0.132,
    "iae_m_s": 0.324,
    "rms_tip_m": 0.0196,
    "max_torque_Nm": 427.0,
    "saturated_frac": 0.0,
    "qp_fallbacks": 0,
    "step_ms_median": 5.792,
    "step_ms_p99": 17.046,
    "rejected_samples": 11,
    "sensor_failures": 0,
}


def _widest(ratios: bool) -> TextTable:
    """The report's widest table: the metrics of every built-in scenario × controller (+ the limit ratios)."""
    assert set(VALUES) == set(METRIC_COLUMNS)
    recs = [MetricsRecord(s, c, VALUES) for s in tuple(BUILTIN_TABLES) for c in CONTROLLER_NAMES]
    return metrics_table(recs, ratios={(r.scenario, r.controller): (1.25, 1.01) for r in recs} if ratios else None)


def _pdf_text(t: TextTable, size: float) -> str:
    pdf = _Doc("tables")
    pdf.add_page()
    _table(pdf, t, size)
    reader = PdfReader(io.BytesIO(pdf.finish()))
    return "\n".join(p.extract_text() for p in reader.pages)


@pytest.mark.parametrize("ratios", [False, True], ids=["report", "with-limit-ratios"])
def test_no_header_word_is_split(ratios: bool) -> None:
    t = _widest(ratios)
    assert len(t.headers) == (15 if ratios else 13)
    assert "rejected samples" in t.headers
    text = _pdf_text(t, 6.5)  # the size the report sets for this table
    flat = re.sub(r"\s+", " ", text)
    for word in {w for h in t.headers for w in h.split()}:
        assert word in flat, f"header word {word!r} split in the PDF"
    for name in tuple(BUILTIN_TABLES):  # the cells' words are kept whole too when they fit
        assert name in flat


def test_layout_keeps_the_widths_when_words_fit_and_shrinks_when_they_do_not() -> None:
    pdf = _Doc("tables")
    pdf.add_page()
    narrow = TextTable(("a", "b"), (("1", "2"),), (1.0, 3.0))
    size, widths = table_layout(pdf, narrow, 8.0)
    assert size == 8.0
    assert widths == pytest.approx((TEXT_W_MM / 4, 3 * TEXT_W_MM / 4))
    wide = TextTable(tuple(f"headerword{i:02d}" for i in range(10)), (tuple("x" * 10),))
    size, widths = table_layout(pdf, wide, 9.0)
    assert MIN_TABLE_PT <= size < 9.0
    pdf.set_font(FONT, "B", size)
    assert all(w >= pdf.get_string_width(h) for w, h in zip(widths, wide.headers, strict=True))
    pdf.finish()
