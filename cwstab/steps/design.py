"""The design step: model (+ settings) → design directory (design.json, design.md, the C export, the target figures).

With a target (``--target cortex-m4``) the step also measures the design on it
(:func:`cwstab.steps.target.measure_target`: footprint.json, embedded.json, the PIL when
QEMU is installed) inside the stage, and design.md states those figures (the same section the
report shows, :mod:`cwstab.report.target_section`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.design_json import design_to_json, dumps_design
from cwstab.artifacts.embedded_json import EMBEDDED_FILE
from cwstab.artifacts.footprint_json import FOOTPRINT_FILE
from cwstab.config import Settings, load_settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.defaults import GridSpec, review_grid
from cwstab.design.dump import defaults_markdown
from cwstab.design.review import DesignReview, review_design
from cwstab.design.review_text import review_markdown
from cwstab.errors import ExportError
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, c_export_refusal, render_gains_header
from cwstab.fileio import atomic_write_text, check_output_path, staged_dir
from cwstab.model import RollModel
from cwstab.registry import EXPORT_TARGETS, names
from cwstab.report.target_section import section_markdown, target_section
from cwstab.steps.design_noise import NoiseChoice, noise_markdown
from cwstab.steps.inputs import load_model, plant_settings
from cwstab.steps.target import measure_target, pil_line, target_failure
from cwstab.validate import check_choice
from cwstab.verify.on_target import TargetRun
from cwstab.verify.qp_bound import design_md_section

DESIGN_JSON = "design.json"
DESIGN_MD = "design.md"
FIRMWARE_DIR = "firmware"
"""The cross builds (:func:`cwstab.export.firmware.build_firmware`) inside the design directory."""

TARGET_BUILDS: dict[str, Callable[..., TargetRun]] = {"cortex-m4": measure_target}
"""The measurement of each name of :data:`cwstab.registry.EXPORT_TARGETS` (a test checks they match)."""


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
        The target measurement's summary (flash, RAM, iterations, PIL) when a target was asked for.
    target_failure : str or None
        Why the target measurement fails its check (:func:`cwstab.steps.target.target_failure`), or None.
    """

    design: EstimationMPCDesign
    review: DesignReview
    content_hash: str
    files: tuple[Path, ...]
    target_summary: str | None = None
    target_failure: str | None = None


def _stderr(model_path: Path | None, delay: float | None) -> dict[str, float] | None:
    """The identified standard errors of model.toml (SI; Td's left out when ``--delay`` replaces it)."""
    if model_path is None:
        return None
    from cwstab.artifacts.model_toml import read_model_file

    se = read_model_file(model_path).known_stderr()
    return {k: v for k, v in se.items() if not (k == "Td" and delay is not None)}


def design_inputs(
    model_path: Path | None,
    config: Path | None,
    delay: float | None,
    given: Settings,
    *,
    noise: str = "auto",
    sigma_explicit: bool = False,
    shown_as: tuple[Path, Path] | None = None,
) -> tuple[RollModel, str, Settings, NoiseChoice, GridSpec]:
    """What a design of ``model_path`` is made from: the design model, its source description, the settings
    (the IMU σ chosen, the plant-scaled defaults resolved), that σ choice and the review grid (from the
    model's identified intervals). The design step and :func:`cwstab.api.design` share it. ``shown_as``
    ``(stage, final)``: a model read from a staged directory is named at its final place in the source."""
    model, source = load_model(model_path, delay)
    if shown_as is not None:
        source = source.replace(str(shown_as[0]), str(shown_as[1]), 1)
    # the IMU σ (identified or configured), then the defaults that scale with the plant, from that σ
    settings, choice = plant_settings(given, model, model_path, config, noise=noise, sigma_explicit=sigma_explicit)
    if choice.origin == "identified":
        source += f"; IMU σ {choice.sigma_deg:.6g}° identified (model.toml [noise], --noise {noise})"
    return model, source, settings, choice, review_grid(model, settings.mpc.Ts, _stderr(model_path, delay))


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
    noise: str = "auto",
    sigma_explicit: bool = False,
    shown_as: tuple[Path, Path] | None = None,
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
        Settings object instead of ``config``. Its :attr:`Settings.scaled` keys (a loaded config's unset
        ones) are resolved for the model (:func:`cwstab.design.defaults.apply_defaults`); design.md lists them.
    target : str, optional
        Also measure the design on this target of :data:`cwstab.registry.EXPORT_TARGETS`
        (footprint.json, embedded.json and the builds land in ``out``; design.md states the
        figures); without one a stale footprint.json / embedded.json is removed.
    noise : str
        Which IMU σ to design with (:data:`cwstab.steps.design_noise.NOISE_MODES`): ``"auto"`` (the identified
        σ of model.toml's ``[noise]`` unless the user set σ or the configured σ lies inside the identified
        interval), ``"identified"`` or ``"config"``; design.md says which and why.
    sigma_explicit : bool
        The user set ``noise.imu_sigma_deg`` (``--imu-sigma-deg``; a ``config`` file setting it counts too).
    shown_as : (Path, Path), optional
        ``(stage, final)``: the model.toml lies in a stage of ``final`` (``cwstab run``); its source names
        the final place.

    Raises
    ------
    ConfigError, ModelError, DesignError, ExportError
        Bad settings, model, an unstable design or an output directory that cannot be written.
    """
    check_target(target)
    check_output_path("--out", out, [model_path, config], directory=True)
    given = load_settings(config) if settings is None else settings
    model, source, settings, noise_choice, grid = design_inputs(
        model_path, config, delay, given, noise=noise, sigma_explicit=sigma_explicit, shown_as=shown_as
    )
    design = design_estimation_mpc(model, settings)
    no_c = c_export_refusal(design)  # a design the C cannot run: design.json and design.md only
    if target is not None and no_c is not None:
        raise ExportError(f"--target {target}: {no_c}")
    review = review_design(design, settings, grid)
    doc = design_to_json(design, review, settings, source)
    digest = str(doc["content_hash"])
    names_: list[str] = []
    run: TargetRun | None = None
    with staged_dir(out, "design") as stage:
        atomic_write_text(stage / DESIGN_JSON, dumps_design(doc))
        names_ += [DESIGN_JSON, DESIGN_MD]
        if no_c is None:
            atomic_write_text(stage / HEADER_NAME, render_gains_header(design, digest, double=double))
            written = write_controller_sources(stage, double=double, design=design)
            names_ += [HEADER_NAME, *(Path(p).name for p in written)]
        if target is not None:
            run = TARGET_BUILDS[target](
                design, settings, stage, model_path=model_path, model_label=source, design_hash=digest
            )
            names_ += [FOOTPRINT_FILE, EMBEDDED_FILE]
        title = f"Design review ({source}; design {digest[:16]})"
        qp_md = design_md_section(design, settings, sample=False)  # the QP's size and cap (issue 13)
        if run is not None:
            qp_md += "\n" + "\n".join(section_markdown(target_section(run.embedded))) + "\n"
        qp_md += "\n" + noise_markdown(noise_choice)
        if no_c is not None:
            qp_md += f"\nNo C export: {no_c}; design.json holds the design.\n"
        defaults_md = defaults_markdown(model, given, grid)
        atomic_write_text(stage / DESIGN_MD, review_markdown(review, title=title) + "\n" + qp_md + "\n" + defaults_md)
    # figures and builds of an earlier design (footprint.json, firmware/, ...) that this set does not
    # write are removed by staged_dir: they are the "design" set's entries in the manifest
    if run is None:
        return DesignRun(design, review, digest, tuple(Path(out) / n for n in names_))
    summary = "\n".join([*run.lines, *filter(None, [pil_line(run)])])
    return DesignRun(design, review, digest, tuple(Path(out) / n for n in names_), summary, target_failure(run))
