"""``cwstab design``: design the estimation-based MPC, review it and export it for the microcontroller.

Writes ``design.json`` (every matrix with units, sources, content hash), ``design.md`` (the review),
``cwstab_gains.h`` and, when the C controller export is installed, its sources — all staged and moved
into ``--out`` only when every file is complete.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, load_cli_model
from cwstab.config import Settings, load_settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.review import DesignReview, review_design, review_markdown, summary_lines
from cwstab.errors import ConfigError, ExportError
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.export.design_json import design_to_json, dumps_design
from cwstab.fileio import atomic_write_text, staged_dir
from cwstab.validate import check_choice

TARGETS = ("cortex-m4",)
"""Cross-compilation targets of ``--target``."""
C_CONTROLLER_MODULE = "cwstab.export.c_controller"
"""Module that writes the C controller sources (``write_controller_sources(out_dir, *, double)``)."""
FIRMWARE_MODULE = "cwstab.export.firmware"
"""Module that cross-compiles the exported files (``build_firmware(out_dir)``)."""
FOOTPRINT_FILE = "footprint.json"
"""What the firmware build writes into the design directory (cwstab.export.firmware.FOOTPRINT_FILE)."""

ModelArg = Annotated[
    Path | None,
    typer.Argument(help="model.toml from `cwstab identify` (default: the nominal wing).", show_default=False),
]
OutOpt = Annotated[Path, typer.Option("--out", help="Directory for design.json, design.md, cwstab_gains.h, C files.")]
DoubleOpt = Annotated[bool, typer.Option("--double", help="Export double-precision arrays instead of float32.")]
TargetOpt = Annotated[
    str | None, typer.Option("--target", help="Also cross-compile the exported controller (cortex-m4).")
]


@dataclass(frozen=True, eq=False)
class DesignRun:
    """What one ``cwstab design`` produced."""

    design: EstimationMPCDesign
    review: DesignReview
    content_hash: str
    files: tuple[Path, ...]


def run_design(
    model_path: Path | None,
    config: Path | None,
    delay: float | None,
    out: Path,
    *,
    double: bool = False,
    settings: Settings | None = None,
) -> DesignRun:
    """Design, review and export; every file lands in ``out`` only when all of them are complete.

    Raises
    ------
    ConfigError, ModelError, DesignError, ExportError
        Bad settings, model, an unstable design or an output directory that cannot be written.
    """
    settings = load_settings(config) if settings is None else settings
    model, source = load_cli_model(model_path, delay)
    design = design_estimation_mpc(model, settings)
    review = review_design(design, settings)
    doc = design_to_json(design, review, settings, source)
    digest = str(doc["content_hash"])
    names: list[str] = []
    with staged_dir(out) as stage:
        atomic_write_text(stage / "design.json", dumps_design(doc))
        title = f"Design review ({source}; design {digest[:16]})"
        atomic_write_text(stage / "design.md", review_markdown(review, title=title))
        atomic_write_text(stage / HEADER_NAME, render_gains_header(design, digest, double=double))
        names += ["design.json", "design.md", HEADER_NAME]
        if importlib.util.find_spec(C_CONTROLLER_MODULE) is not None:
            writer = importlib.import_module(C_CONTROLLER_MODULE).write_controller_sources
            names += [Path(p).name for p in writer(stage, double=double)]
    return DesignRun(design, review, digest, tuple(Path(out) / n for n in names))


def build_target(target: str, out: Path) -> object:
    """Cross-compile the files in ``out`` for ``target`` (the firmware module of the export)."""
    check_choice("--target", target, TARGETS)
    if importlib.util.find_spec(FIRMWARE_MODULE) is None:
        raise ExportError(f"--target {target}: the firmware build ({FIRMWARE_MODULE}) is not installed")
    return importlib.import_module(FIRMWARE_MODULE).build_firmware(out)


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
        if target is not None and target not in TARGETS:
            raise ConfigError(f"--target: expected one of {', '.join(TARGETS)}, got {target!r}")
        run = run_design(model, config, delay, out, double=double)
        for line in summary_lines(run.review):
            if not line.startswith("warning: "):
                typer.echo(line)
        for msg in run.review.warnings:
            print(f"cwstab: warning: {msg}", file=sys.stderr)
        typer.echo(f"design {run.content_hash[:16]}: wrote {', '.join(p.name for p in run.files)} to {out}")
        if target is not None:
            typer.echo(str(build_target(target, out)))
        else:  # a footprint measured for an earlier design would be stale
            (out / FOOTPRINT_FILE).unlink(missing_ok=True)
