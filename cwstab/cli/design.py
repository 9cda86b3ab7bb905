"""``cwstab design``: design the estimation-based MPC, review it and export it for the microcontroller.

Writes ``design.json`` (every matrix with units, sources, content hash), ``design.md`` (the review),
``cwstab_gains.h`` and the C controller sources — all staged and moved into ``--out`` only when every
file is complete (:func:`cwstab.steps.design.design_step`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt
from cwstab.design.review_text import summary_lines
from cwstab.registry import EXPORT_TARGETS, help_list
from cwstab.steps.design import design_step

ModelArg = Annotated[
    Path | None,
    typer.Argument(help="model.toml from `cwstab identify` (default: the nominal wing).", show_default=False),
]
OutOpt = Annotated[Path, typer.Option("--out", help="Directory for design.json, design.md, cwstab_gains.h, C files.")]
DoubleOpt = Annotated[bool, typer.Option("--double", help="Export double-precision arrays instead of float32.")]
TargetOpt = Annotated[
    str | None,
    typer.Option("--target", help=f"Also cross-compile the exported controller ({help_list(EXPORT_TARGETS)})."),
]


def register(app: typer.Typer) -> None:
    """Register ``design`` on ``app``."""

    @app.command("design")
    def design_cmd(
        out: OutOpt,
        model: ModelArg = None,
        config: ConfigOpt = None,
        delay: DelayOpt = None,
        double: DoubleOpt = False,
        target: TargetOpt = None,
    ) -> None:
        """Design observer + MPC from a model, print the design review, export design.json and the C header."""
        run = design_step(model, config, delay, out, double=double, target=target)
        for line in summary_lines(run.review):
            if not line.startswith("warning: "):
                typer.echo(line)
        for msg in run.review.warnings:
            print(f"cwstab: warning: {msg}", file=sys.stderr)
        typer.echo(f"design {run.content_hash[:16]}: wrote {', '.join(p.name for p in run.files)} to {out}")
        if run.target_summary is not None:
            typer.echo(run.target_summary)
