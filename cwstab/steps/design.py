"""The design step: model (+ settings) → design directory (design.json, design.md, the C export, footprint)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.design_json import design_to_json, dumps_design
from cwstab.artifacts.footprint_json import FOOTPRINT_FILE
from cwstab.config import Settings, load_settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.review import DesignReview, review_design, review_markdown
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.export.firmware import build_firmware
from cwstab.export.qp_bound import design_md_section
from cwstab.fileio import atomic_write_text, staged_dir
from cwstab.registry import EXPORT_TARGETS, names
from cwstab.steps.inputs import load_model
from cwstab.validate import check_choice

DESIGN_JSON = "design.json"
DESIGN_MD = "design.md"

TARGET_BUILDS: dict[str, Callable[[Path], object]] = {"cortex-m4": build_firmware}
"""The cross-build of each name of :data:`cwstab.registry.EXPORT_TARGETS` (a test checks they match)."""


@dataclass(frozen=True, eq=False)
class DesignRun:
    """What one design step produced.

    Attributes
    ----------
    design : EstimationMPCDesign
        The design.
    review : DesignReview
        Its review.
    content_hash : str
        design.json's content hash.
    files : tuple of Path
        The files written (in the output directory).
    target_summary : str or None
        The cross-build's summary (flash, RAM) when a target was asked for.
    """

    design: EstimationMPCDesign
    review: DesignReview
    content_hash: str
    files: tuple[Path, ...]
    target_summary: str | None = None


def check_target(target: str | None) -> str | None:
    """``target`` if it is a registered export target (or None); ConfigError otherwise."""
    return None if target is None else check_choice("--target", target, names(EXPORT_TARGETS))


def design_step(
    model_path: Path | None,
    config: Path | None,
    delay: float | None,
    out: Path,
    *,
    double: bool = False,
    settings: Settings | None = None,
    target: str | None = None,
) -> DesignRun:
    """Design, review and export; every file lands in ``out`` only when all of them are complete.

    Parameters
    ----------
    model_path : Path or None
        model.toml (the nominal wing when None).
    config : Path or None
        Settings TOML (ignored when ``settings`` is given).
    delay : float or None
        Override of the model's Td, s.
    out : Path
        The design directory.
    double : bool
        Export double-precision arrays.
    settings : Settings, optional
        Settings object instead of ``config``.
    target : str, optional
        Also cross-compile for this target of :data:`cwstab.registry.EXPORT_TARGETS` (its
        footprint.json lands in ``out``); without one a stale footprint.json is removed.

    Raises
    ------
    ConfigError, ModelError, DesignError, ExportError
        Bad settings, model, an unstable design or an output directory that cannot be written.
    """
    check_target(target)
    settings = load_settings(config) if settings is None else settings
    model, source = load_model(model_path, delay)
    design = design_estimation_mpc(model, settings)
    review = review_design(design, settings)
    doc = design_to_json(design, review, settings, source)
    digest = str(doc["content_hash"])
    names_: list[str] = []
    with staged_dir(out) as stage:
        atomic_write_text(stage / DESIGN_JSON, dumps_design(doc))
        title = f"Design review ({source}; design {digest[:16]})"
        qp_md = design_md_section(design, settings, sample=target is not None)  # export's section (issue 13)
        atomic_write_text(stage / DESIGN_MD, review_markdown(review, title=title) + "\n" + qp_md)
        atomic_write_text(stage / HEADER_NAME, render_gains_header(design, digest, double=double))
        names_ += [DESIGN_JSON, DESIGN_MD, HEADER_NAME]
        names_ += [Path(p).name for p in write_controller_sources(stage, double=double)]
    summary = None
    if target is not None:
        summary = str(TARGET_BUILDS[target](out))
    else:  # a footprint measured for an earlier design would be stale
        (Path(out) / FOOTPRINT_FILE).unlink(missing_ok=True)
    return DesignRun(design, review, digest, tuple(Path(out) / n for n in names_), summary)
