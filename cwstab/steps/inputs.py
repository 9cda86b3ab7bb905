"""The inputs every step shares: the design model from a model.toml (or the nominal wing) and a ``--delay``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from cwstab.artifacts.model_toml import design_model, read_design_model
from cwstab.config import Settings
from cwstab.fileio import sha256_file
from cwstab.model import RollModel

if TYPE_CHECKING:
    from cwstab.steps.design_noise import NoiseChoice


def load_model(model_path: Path | None, delay: float | None) -> tuple[RollModel, str]:
    """The design model and a description of its source (path and SHA-256, any ``--delay``).

    No path gives the nominal wing. A model without Td (not identifiable) needs ``delay``. A model with a
    motor lag Tm is designed with ``Td_eff = Td + Tm`` (and Tm = 0), stated in the source description
    (:func:`cwstab.artifacts.model_toml.design_model`).
    """
    if model_path is None:
        model, notes = design_model(RollModel.nominal(), delay)
        source = "nominal wing"
    else:
        model, notes = read_design_model(model_path, delay)
        source = f"{model_path} (sha256 {sha256_file(model_path)})"
    return model, "; ".join((source, *notes))


def plant_settings(
    settings: Settings,
    model: RollModel,
    model_path: Path | None,
    config: Path | None,
    *,
    noise: str = "auto",
    sigma_explicit: bool = False,
) -> tuple[Settings, NoiseChoice]:
    """The settings every step designs ``model`` with, and the IMU σ chosen (for design.md and the source).

    The IMU σ is chosen as ``cwstab design`` chooses it (:func:`cwstab.steps.design_noise.choose_noise`: the
    identified ``[noise]`` of ``model_path`` unless the user set σ — ``sigma_explicit`` or the ``config`` file —
    or the configured σ lies inside the identified interval), then the defaults a config leaves unset are
    resolved for the model (:func:`cwstab.design.defaults.apply_defaults`). So ``compare``, ``sweep``, ``tune``
    and ``limit`` without ``--design`` simulate the design ``cwstab design`` would make; on the paper's wing both
    steps are the identity.
    """
    from cwstab.design.defaults import apply_defaults
    from cwstab.steps.design_noise import choose_noise, config_sets_sigma, model_noise

    explicit = sigma_explicit or config_sets_sigma(config)
    chosen, choice = choose_noise(settings, model_noise(model_path), noise, explicit=explicit)
    return apply_defaults(model, chosen), choice
