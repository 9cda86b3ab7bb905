"""``cwstab run PROJECT``: the whole pipeline on a project file's logs (identify → design → compare → report).

``make report PROJECT=rig/cwstab.toml`` runs this command (mk/report.mk).
"""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import examples

ProjectArg = Annotated[
    Path,
    typer.Argument(help="Project file (cwstab.toml: logs, identify options, τmax, scenarios; docs/report.md)."),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Output directory (default: the project's [project] out, else reports/NAME).",
        show_default=False,
    ),
]

EPILOG = examples(
    "cwstab run tests/data/rig/cwstab.toml",
    "cwstab run rig/cwstab.toml --out reports/rig",
)


def register(app: typer.Typer) -> None:
    """Register ``run`` on ``app``."""

    @app.command("run", epilog=EPILOG)
    def run_cmd(project: ProjectArg, out: OutOpt = None) -> None:
        """Identify, design, compare and report on a project's own logs, into one output directory."""
        from cwstab.artifacts.project_toml import read_project, with_out
        from cwstab.steps.project import run_project

        proj = with_out(read_project(project), out)
        run = run_project(proj, progress=typer.echo)
        typer.echo(f"wrote {run.out} (report: {run.report})")
