"""``cwstab report``: assemble report.md + report.pdf + figures from the outputs of identify, design, compare."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt
from cwstab.config import load_settings
from cwstab.errors import ReportError
from cwstab.fileio import staged_dir

ModelOpt = Annotated[Path, typer.Option("--model", help="model.toml written by `cwstab identify`.")]
DesignOpt = Annotated[
    Path, typer.Option("--design", help="Output directory of `cwstab design` (design.json, C files).")
]
CompareOpt = Annotated[
    Path, typer.Option("--compare", help="Output directory of `cwstab compare` (metrics.csv, trajectories.csv).")
]
IdentifyOpt = Annotated[
    Path | None, typer.Option("--identify", help="Report directory of `cwstab identify --report` (its figures).")
]
OutOpt = Annotated[Path, typer.Option("--out", help="Write report.md, report.pdf and figures/ here.")]


def write_report(
    model: Path, design: Path, compare: Path, out: Path, identify: Path | None = None, config: Path | None = None
) -> list[Path]:
    """Assemble the report and write it into ``out`` (staged: nothing half-written). Returns the paths."""
    from cwstab.report.assemble import assemble_report
    from cwstab.report.figures import render_figures
    from cwstab.report.markdown import render_markdown
    from cwstab.report.pdf import render_pdf

    settings = load_settings(config)
    for path, what in ((model, "model file"), (design, "design directory"), (compare, "compare directory")):
        if not path.exists():
            raise ReportError(f"{path}: {what} not found")
    report = assemble_report(model, design, compare, identify_dir=identify, settings=settings)
    made_with = report.design.settings_digest
    if config is not None and made_with is not None and made_with != settings.digest():
        raise ReportError(
            f"{config}: settings hash {settings.digest()} differs from the {made_with} that "
            f"{report.design.path} was designed with (re-run cwstab design with this config)"
        )
    with staged_dir(out) as stage:
        figs = render_figures(report, stage)
        (stage / "report.md").write_text(render_markdown(report, figs), encoding="utf-8")
        (stage / "report.pdf").write_bytes(render_pdf(report, figs, stage))
    return [out / "report.md", out / "report.pdf", *(out / f.file for f in figs)]


def register(app: typer.Typer) -> None:
    """Register ``report`` on ``app``."""

    @app.command("report")
    def report_cmd(
        model: ModelOpt,
        design: DesignOpt,
        compare: CompareOpt,
        out: OutOpt,
        identify: IdentifyOpt = None,
        config: ConfigOpt = None,
    ) -> None:
        """Assemble the Markdown + PDF report (identification, design review, comparison, paper claims)."""
        paths = write_report(model, design, compare, out, identify=identify, config=config)
        typer.echo(f"wrote {paths[0]}, {paths[1]} and {len(paths) - 2} figures")
