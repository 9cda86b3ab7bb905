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

from cwstab.config import Settings, load_settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.review import DesignReview, review_design, review_markdown, summary_lines
from cwstab.errors import ConfigError, ExportError, ModelError
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.export.design_json import design_to_json, dumps_design
from cwstab.fileio import atomic_write_text, sha256_file, staged_dir
from cwstab.model import RollModel, read_model_toml
from cwstab.validate import check_choice, check_scalar

TARGETS = ("cortex-m4",)
"""Cross-compilation targets of ``--target``."""
C_CONTROLLER_MODULE = "cwstab.export.c_controller"
"""Module that writes the C controller sources (``write_controller_sources(out_dir, *, double)``)."""
FIRMWARE_MODULE = "cwstab.export.firmware"
FOOTPRINT_FILE = "footprint.json"
"""What the firmware build writes into the design directory (cwstab.export.firmware.FOOTPRINT_FILE)."""
"""Module that cross-compiles the exported files (``build_firmware(out_dir)``)."""

ModelArg = Annotated[
    Path | None,
    typer.Argument(help="model.toml from `cwstab identify` (default: the nominal wing).", show_default=False),
]
ConfigOpt = Annotated[Path | None, typer.Option("--config", help="Settings TOML (observer, mpc, wing tables).")]
DelayOpt = Annotated[
    float | None, typer.Option("--delay", help="Input delay Td in s (overrides the model's; needed if it has none).")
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


def load_design_model(model_path: Path | None, delay: float | None) -> tuple[RollModel, str]:
    """The design model and a description of its source (path and SHA-256, any ``--delay``)."""
    if delay is not None:
        delay = check_scalar("--delay", delay, low=0.0, error=ModelError)
    if model_path is None:
        model, source = RollModel.nominal(), "nominal wing"
    else:
        model = read_model_toml(model_path)
        source = f"{model_path} (sha256 {sha256_file(model_path)})"
        if model.Td is None and delay is None:
            raise ModelError(
                f"{model_path}: the model has no Td (the delay was not identifiable); give it with --delay SECONDS"
            )
    if delay is not None:
        model = model.with_delay(delay)
        source += f"; Td = {delay:.17g} s from --delay"
    return model, source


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
    model, source = load_design_model(model_path, delay)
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
