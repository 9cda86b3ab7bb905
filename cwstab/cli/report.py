"""``cwstab report``: assemble report.md + report.pdf + figures from the outputs of identify, design, compare."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, examples

ModelOpt = Annotated[Path, typer.Option("--model", help="model.toml written by `cwstab identify`.")]
DesignOpt = Annotated[
    Path, typer.Option("--design", help="Output directory of `cwstab design` (design.json, C files).")
]
CompareOpt = Annotated[
    Path, typer.Option("--compare", help="Output directory of `cwstab compare` (metrics.csv, trajectories.csv).")
]
IdentifyOpt = Annotated[
    Path | None,
    typer.Option(
        "--identify",
        help="Report directory of `cwstab identify --report` (its figures; default: none).",
        show_default=False,
    ),
]
OutOpt = Annotated[Path, typer.Option("--out", help="Write report.md, report.pdf and figures/ here.")]
TuneOpt = Annotated[
    Path | None,
    typer.Option(
        "--tune", help="Output directory of `cwstab tune`: adds a tuning section (default: none).", show_default=False
    ),
]
SweepOpt = Annotated[
    Path | None,
    typer.Option(
        "--sweep",
        help="Output directory of `cwstab sweep`: adds a robustness section (default: none).",
        show_default=False,
    ),
]


EPILOG = examples(
    "cwstab report --model model.toml --design design --compare cmp --out report",
    "cwstab report --model model.toml --design design --compare cmp --identify ident --sweep sweep --out report",
)


def register(app: typer.Typer) -> None:
    """Register ``report`` on ``app``."""

    @app.command("report", epilog=EPILOG)
    def report_cmd(
        model: ModelOpt,
        design: DesignOpt,
        compare: CompareOpt,
        out: OutOpt,
        identify: IdentifyOpt = None,
        config: ConfigOpt = None,
        sweep: SweepOpt = None,
        tune: TuneOpt = None,
    ) -> None:
        """Assemble the Markdown + PDF report (identification, design review, comparison, paper claims)."""
        from cwstab.steps.report import report_step  # matplotlib and fpdf only when running

        paths = report_step(model, design, compare, out, identify=identify, config=config, sweep=sweep, tune=tune)
        typer.echo(f"wrote {paths[0]}, {paths[1]} and {len(paths) - 2} figures")
