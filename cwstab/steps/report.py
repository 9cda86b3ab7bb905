"""The report step: model.toml + design dir + compare dir (+ identify dir) → report.md, report.pdf, figures/."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from cwstab.config import Settings, load_settings
from cwstab.errors import ReportError
from cwstab.fileio import check_output_path, staged_dir
from cwstab.report.assemble import Report, assemble_report
from cwstab.report.extra_sections import extra_sections, sections_markdown
from cwstab.report.figures import render_figures
from cwstab.report.markdown import render_markdown
from cwstab.report.pdf import render_pdf
from cwstab.report.robustness import read_robustness, robustness_markdown


def _moved(p: Path, stage: Path, final: Path) -> Path:
    """``p`` under ``final`` when it lies under ``stage``, else ``p``."""
    return final / p.relative_to(stage) if p.is_relative_to(stage) else p


def _shown_under(report: Report, stage: Path, final: Path) -> Report:
    """``report`` with the model, design and comparison paths under ``stage`` shown under ``final``."""

    def moved(p: Path) -> Path:
        return _moved(p, stage, final)

    return dataclasses.replace(
        report,
        ident=dataclasses.replace(report.ident, path=moved(report.ident.path)),
        design=dataclasses.replace(report.design, path=moved(report.design.path)),
        compare=dataclasses.replace(report.compare, path=moved(report.compare.path)),
    )


def report_step(
    model: Path,
    design: Path,
    compare: Path,
    out: Path,
    identify: Path | None = None,
    config: Path | None = None,
    sweep: Path | None = None,
    tune: Path | None = None,
    settings: Settings | None = None,
    shown_as: tuple[Path, Path] | None = None,
    title: str | None = None,
) -> list[Path]:
    """Assemble the report and write it into ``out`` (staged: nothing half-written). Returns the paths.

    ``settings`` (instead of ``config``; a project's, :mod:`cwstab.steps.project`) must be those the design
    was made with, as a config's must. ``shown_as = (stage, final)``: input paths under ``stage`` are shown
    under ``final`` (the project pipeline's inputs are in its stage until it commits). ``title`` replaces the
    report's title (a project's name).

    Raises
    ------
    ReportError, ConfigError
        A missing or malformed input, or a config whose digest differs from the design's.
    ExportError
        ``out`` is one of the inputs.
    """
    check_output_path("--out", out, [model, design, compare, identify, config], directory=True)
    given = settings is not None
    settings = settings if settings is not None else load_settings(config)
    for path, what in ((model, "model file"), (design, "design directory"), (compare, "compare directory")):
        if not path.exists():
            raise ReportError(f"{path}: {what} not found")
    report = assemble_report(model, design, compare, identify_dir=identify, settings=settings)
    if shown_as is not None:
        report = _shown_under(report, *shown_as)
    if title is not None:
        report = dataclasses.replace(report, title=title)
    made_with = report.design.settings_digest
    if (config is not None or given) and made_with is not None and made_with != settings.digest():
        raise ReportError(
            f"{config or 'the settings'}: settings hash {settings.digest()} differs from the {made_with} that "
            f"{report.design.path} was designed with (re-run cwstab design with this config)"
        )
    if tune is not None and not tune.is_dir():
        raise ReportError(f"{tune}: tuning directory not found")
    with staged_dir(out, "report") as stage:
        figs = render_figures(report, stage)
        md = render_markdown(report, figs)
        shown = _moved(sweep, *shown_as) if sweep is not None and shown_as is not None else None
        rob = read_robustness(sweep, stage, shown) if sweep is not None else None
        if rob is not None:
            md += "\n\n" + robustness_markdown(rob)
        extras = extra_sections(compare, tune, stage)  # the limit (compare --limit) and tuning sections, last
        md += sections_markdown(extras)
        (stage / "report.md").write_text(md, encoding="utf-8")
        (stage / "report.pdf").write_bytes(render_pdf(report, figs, stage, robustness=rob, extras=extras))
    extra = rob.figures if rob is not None else ()
    extra_files = [out / f for sec in extras for f, _ in sec.figures]
    return [out / "report.md", out / "report.pdf", *(out / f.file for f in (*figs, *extra)), *extra_files]
