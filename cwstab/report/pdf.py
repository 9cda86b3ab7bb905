"""``report.pdf``: the report typeset with fpdf2, from the same :class:`Report` as the Markdown.

fpdf2 is pure Python (pip only: no LaTeX, no system libraries), embeds TrueType fonts with
Unicode (θ, τ, ±, ·), lays out real tables with wrapped cells, and adds bookmarks; the font is
the DejaVu Sans matplotlib already ships, so nothing else is downloaded. Layout: A4 portrait,
a title block, one bookmarked heading per section, tables as tables, figures at the full text
width with a numbered caption kept on the same page, and "page N of M" in every footer.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
from fpdf import FPDF
from fpdf.fonts import FontFace
from PIL import Image  # a matplotlib dependency

from cwstab.report.assemble import Report
from cwstab.report.extra_sections import ExtraSection
from cwstab.report.figures import FigureRef
from cwstab.report.markdown import (
    FIT_NOTE,
    FOOTPRINT_NOTE,
    NO_FOOTPRINT,
    SECTIONS,
    TextTable,
    claims_table,
    eig_table,
    files_table,
    fit_table,
    front_table,
    loop_eig_caption,
    margin_table,
    metrics_table,
    param_table,
    sources_table,
    study_note,
    study_table,
)
from cwstab.report.robustness import TITLE as ROBUSTNESS_TITLE
from cwstab.report.robustness import Robustness
from cwstab.report.sensors_section import TITLE as SENSORS_TITLE
from cwstab.report.target_section import NOT_MEASURED, target_section

FONT = "DejaVu"
MARGIN_MM = 15.0
TEXT_W_MM = 210.0 - 2 * MARGIN_MM
STATUS_COLOR = {"met": (20, 120, 40), "not met": (190, 30, 30), "no data": (120, 120, 120)}
"""Text colour of the paper-claims verdicts."""


def _font_dir() -> Path:
    return Path(matplotlib.get_data_path()) / "fonts" / "ttf"


class _Doc(FPDF):
    """A4 document with a running header (title) and a "page N of M" footer."""

    def __init__(self, title: str) -> None:
        super().__init__(orientation="portrait", unit="mm", format="A4")
        self.report_title = title
        fd = _font_dir()
        self.add_font(FONT, "", str(fd / "DejaVuSans.ttf"))
        self.add_font(FONT, "B", str(fd / "DejaVuSans-Bold.ttf"))
        self.add_font(FONT, "I", str(fd / "DejaVuSans-Oblique.ttf"))
        self.set_margins(MARGIN_MM, MARGIN_MM, MARGIN_MM)
        self.set_auto_page_break(True, margin=18)
        self.set_title(title)
        self.set_creator("cwstab")

    def finish(self) -> bytes:
        """The PDF bytes; closes the font files fpdf2 (fontTools) keeps open (a ResourceWarning otherwise)."""
        data = bytes(self.output())
        for font in self.fonts.values():
            tt = getattr(font, "ttfont", None)
            if tt is not None:
                tt.close()
        return data

    def header(self) -> None:
        if self.page_no() == 1:
            return
        self.set_font(FONT, "I", 7)
        self.set_text_color(110)
        self.cell(0, 5, self.report_title, align="R", new_x="LMARGIN", new_y="NEXT")
        self.set_text_color(0)
        self.ln(2)

    def footer(self) -> None:
        self.set_y(-12)
        self.set_font(FONT, "", 8)
        self.set_text_color(110)
        self.cell(0, 6, f"page {self.page_no()} of {{nb}}", align="C")
        self.set_text_color(0)


def _plain(s: str) -> str:
    return s.replace("**", "").replace("`", "")


def _para(pdf: _Doc, text: str, size: float = 9.5, style: str = "") -> None:
    pdf.set_font(FONT, style, size)
    pdf.multi_cell(0, size * 0.5, _plain(text), align="L", new_x="LMARGIN", new_y="NEXT")
    pdf.ln(1.5)


def _need(pdf: _Doc, mm: float) -> None:
    """Start a new page unless ``mm`` millimetres are left (keeps a label with its table)."""
    if pdf.get_y() + mm > pdf.page_break_trigger:
        pdf.add_page()


def _heading(pdf: _Doc, text: str, level: int = 0) -> None:
    size = 14 if level == 0 else 11
    if pdf.get_y() > pdf.h - 50:
        pdf.add_page()
    pdf.start_section(text, level=level)
    pdf.ln(2)
    pdf.set_font(FONT, "B", size)
    pdf.cell(0, size * 0.55, text, new_x="LMARGIN", new_y="NEXT")
    pdf.ln(2)


PADDING_MM = 0.8
"""Cell padding of the tables (each side), mm."""
MIN_TABLE_PT = 5.0
"""Smallest font a table is shrunk to so that its words fit their columns, pt."""


def _longest_words(pdf: _Doc, cells: Sequence[str], style: str, size: float) -> float:
    """Width of the longest word of ``cells`` in the table font, mm (0 for empty cells)."""
    pdf.set_font(FONT, style, size)
    return max((pdf.get_string_width(w) for c in cells for w in _plain(c).split()), default=0.0)


def _fit_widths(weights: Sequence[float], minimum: Sequence[float], total: float) -> tuple[float, ...] | None:
    """Widths proportional to ``weights`` summing to ``total``, none below its ``minimum``; None if impossible.

    Columns whose share is below their minimum get the minimum; the rest is shared by the others in
    proportion to their weights, until no column is short.
    """
    if sum(minimum) > total:
        return None
    fixed: dict[int, float] = {}
    while True:
        free = [j for j in range(len(weights)) if j not in fixed]
        room = total - sum(fixed.values())
        scale = room / sum(weights[j] for j in free) if free else 0.0
        short = [j for j in free if weights[j] * scale < minimum[j]]
        if not short:
            return tuple(fixed.get(j, weights[j] * scale) for j in range(len(weights)))
        fixed.update({j: minimum[j] for j in short})


def table_layout(pdf: _Doc, t: TextTable, size: float) -> tuple[float, tuple[float, ...]]:
    """Font size (pt) and column widths (mm) so that no word breaks inside a column.

    Each column gets its relative width (``t.widths``) unless its longest word needs more. The first
    font size from ``size`` down to :data:`MIN_TABLE_PT` (0.5 pt steps) at which every word of the
    headers (bold) and of the cells fits is used; failing that, the first at which the headers' words
    fit (a long cell word may then break); failing that, the relative widths at ``size``.
    """
    weights = t.widths or tuple(1.0 for _ in t.headers)
    pad = 2 * PADDING_MM + 0.4  # both paddings and a little room for the cell borders
    sizes = [size]
    while sizes[-1] > MIN_TABLE_PT:
        sizes.append(max(MIN_TABLE_PT, sizes[-1] - 0.5))
    for with_cells in (True, False):
        for pt in sizes:
            minimum = [_longest_words(pdf, [h], "B", pt) + pad for h in t.headers]
            if with_cells:
                cols = [[row[j] for row in t.rows if j < len(row)] for j in range(len(minimum))]
                minimum = [max(m, _longest_words(pdf, c, "", pt) + pad) for m, c in zip(minimum, cols, strict=True)]
            widths = _fit_widths(weights, minimum, TEXT_W_MM)
            if widths is not None:
                return pt, widths
    return size, tuple(w * TEXT_W_MM / sum(weights) for w in weights)


def _table(pdf: _Doc, t: TextTable, size: float = 7.5) -> None:
    if not t.rows:
        return
    size, widths = table_layout(pdf, t, size)
    pdf.set_font(FONT, "", size)
    with pdf.table(
        col_widths=widths,
        width=TEXT_W_MM,
        text_align="LEFT",
        line_height=size * 0.5,
        padding=PADDING_MM,
        headings_style=FontFace(family=FONT, emphasis="BOLD", size_pt=size, fill_color=(225, 228, 235)),
        first_row_as_headings=True,
        repeat_headings=1,
    ) as table:
        for row in (t.headers, *t.rows):
            r = table.row()
            for cell in row:
                color = STATUS_COLOR.get(cell) if row is not t.headers else None
                style = FontFace(emphasis="BOLD", color=color) if color else None
                r.cell(_plain(cell), style=style)
    pdf.ln(3)


def _figure(pdf: _Doc, root: Path, ref: FigureRef, number: int) -> None:
    path = root / ref.file
    with Image.open(path) as im:
        w_px, h_px = im.size
    w_mm = TEXT_W_MM * (0.8 if ref.section == "identification" else 1.0)
    h_mm = w_mm * h_px / w_px
    caption = f"Figure {number}: {ref.caption}"
    if pdf.get_y() + h_mm + 12 > pdf.page_break_trigger:
        pdf.add_page()
    pdf.image(str(path), x=MARGIN_MM + (TEXT_W_MM - w_mm) / 2, w=w_mm, h=h_mm)
    pdf.ln(1)
    pdf.set_font(FONT, "I", 8)
    pdf.multi_cell(0, 4, caption, new_x="LMARGIN", new_y="NEXT")
    pdf.ln(3)


def render_pdf(
    r: Report,
    figs: tuple[FigureRef, ...],
    root: Path,
    robustness: Robustness | None = None,
    extras: Sequence[ExtraSection] = (),
) -> bytes:
    """The PDF bytes of the report; figure files are read from ``root / ref.file``.

    ``robustness`` (a ``cwstab sweep`` directory read by :mod:`cwstab.report.robustness`) adds its section;
    ``extras`` (the limit and tuning sections, :mod:`cwstab.report.extra_sections`) go last.
    """
    pdf = _Doc(r.title)
    pdf.set_author("cwstab")
    pdf.add_page()
    pdf.set_font(FONT, "B", 17)
    pdf.multi_cell(0, 8, r.title, align="L", new_x="LMARGIN", new_y="NEXT")
    pdf.ln(2)
    pdf.set_font(FONT, "", 9)
    pdf.cell(
        0, 5, f"cwstab {r.version} · {r.generated_utc} · settings {r.settings_digest}", new_x="LMARGIN", new_y="NEXT"
    )
    pdf.ln(3)
    n = [0]

    def figures(section: str) -> None:
        for ref in figs:
            if ref.section == section:
                n[0] += 1
                _figure(pdf, root, ref, n[0])

    _heading(pdf, SECTIONS[0])
    _table(pdf, front_table(r), 8)
    _para(pdf, "Verdict", 10, "B")
    for v in r.verdict:
        _para(pdf, f"• {v}", 9.5)

    pdf.add_page()
    _heading(pdf, SECTIONS[1])
    _table(pdf, param_table(r), 8)
    if r.ident.fits:
        _need(pdf, 30)
        _para(pdf, FIT_NOTE, 9)
        _table(pdf, fit_table(r))
    if r.ident.sources:
        _need(pdf, 30)
        _para(pdf, "Source logs:", 9)
        _table(pdf, sources_table(r), 6.5)
    for k, v in r.ident.identifiability:
        _para(pdf, f"{k}: {v}", 8.5)
    if not any(f.section == "identification" for f in figs):
        _para(pdf, "No identify report directory was given (--identify): no measured-vs-model plots.", 8.5, "I")
    figures("identification")

    pdf.add_page()
    _heading(pdf, SECTIONS[2])
    d = r.design
    if d.observer_method:
        _para(pdf, f"Observer: {d.observer_method}.", 9)
    if d.observer_eigenvalues or d.loop_eigenvalues:
        _para(pdf, loop_eig_caption(r), 9)
        _table(pdf, eig_table(r), 8)
    else:
        _para(pdf, "design.json holds no review (eigenvalues, margins).", 9, "I")
    _table(pdf, margin_table(r), 8)
    for w in d.warnings:
        _para(pdf, f"warning: {w}", 8.5)
    figures("design")
    _need(pdf, 30)
    _para(pdf, "Exported files:", 9)
    _table(pdf, files_table(r), 6.5)
    if d.footprint:
        _para(pdf, FOOTPRINT_NOTE + "; ".join(f"{a}: {b}" for a, b in d.footprint) + ".", 9)
    else:
        _para(pdf, NO_FOOTPRINT.replace("`", ""), 9)
    if d.embedded is not None:
        tsec = target_section(d.embedded)
        _heading(pdf, tsec.title, level=1)
        for b in tsec.blocks:
            if isinstance(b, TextTable):
                _table(pdf, b, 6.5)
            else:
                _para(pdf, b.replace("`", ""), 8.5)
    else:
        _para(pdf, NOT_MEASURED.replace("`", ""), 9)

    pdf.add_page()
    _heading(pdf, SECTIONS[3])
    _table(pdf, metrics_table(r), 6.5)
    if r.compare.study:
        _para(pdf, study_note(r).replace("`", ""), 9)
        _table(pdf, study_table(r), 7)
    figures("comparison")

    if r.shows_claims:
        pdf.add_page()
        _heading(pdf, SECTIONS[4])
        _para(pdf, "Each claim of the paper next to what this run measured; the verdict is computed from the data.", 9)
        _table(pdf, claims_table(r), 7)
    if r.sensors is not None:  # cwstab/report/sensors_section.py
        pdf.add_page()
        _heading(pdf, SENSORS_TITLE)
        for part in r.sensors.parts:
            _heading(pdf, part.title, level=1)
            for p in part.paragraphs:
                _para(pdf, p.replace("`", ""), 9)
            if part.rows:
                _table(pdf, TextTable(part.headers, part.rows), 7)
        figures("sensors")
    if robustness is not None:
        pdf.add_page()
        _heading(pdf, ROBUSTNESS_TITLE)
        _para(pdf, robustness.intro, 9)
        _table(pdf, robustness.table, 6.5)
        for note in robustness.notes:
            _para(pdf, f"• {note}", 9)
        for ref in robustness.figures:
            n[0] += 1
            _figure(pdf, root, ref, n[0])
    for sec in extras:  # the limit and tuning sections (cwstab/report/extra_sections.py)
        pdf.add_page()
        _heading(pdf, sec.title)
        for p in sec.paragraphs:
            _para(pdf, p, 9)
        _table(pdf, TextTable(sec.headers, sec.rows), 7)
        for file, caption in sec.figures:
            n[0] += 1
            _figure(pdf, root, FigureRef(sec.key, file, caption), n[0])
    return pdf.finish()
