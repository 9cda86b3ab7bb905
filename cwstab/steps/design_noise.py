"""Which IMU σ a design uses: the configured ``[noise] imu_sigma_deg`` or the σ identified in model.toml's ``[noise]``.

The choice (``cwstab design --noise``, docs/design.md "Measurement noise"):

- ``config``: the configured σ, always.
- ``identified``: the identified angle σ when the model has one (else the configured σ, said so).
- ``auto`` (default): the configured σ when the user set it (``--imu-sigma-deg`` or ``[noise] imu_sigma_deg``
  in the config file), when the model has no identified σ, or when the configured σ lies inside the identified
  95 % interval (the data agree with it: nothing to change, so a design of the paper's wing from its logs is
  the design of today), or when identify found the angle noise not white at the log's rate (a filtered or
  interpolated attitude, whose white σ understates what the controller sees); otherwise the identified σ.

The override replaces ``settings.noise.imu_sigma_deg`` before the design, so everything derived from that one
setting follows it (the innovation gate, the stale-reading rule, the simulated noise of ``compare --design``, and
the Kalman R and other defaults where they are derived from σ); the settings stored in design.json carry the σ
used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.model_toml import NoiseEntry, read_model_file
from cwstab.config import Settings
from cwstab.errors import ConfigError
from cwstab.fileio import read_toml
from cwstab.validate import check_choice

NOISE_MODES = ("auto", "identified", "config")
"""Values of ``cwstab design --noise``."""


@dataclass(frozen=True)
class NoiseChoice:
    """The σ a design uses and why."""

    sigma_deg: float
    """IMU white σ on the roll angle used by the design, deg."""
    origin: str
    """``"config"`` or ``"identified"``."""
    reason: str
    """One sentence for design.md."""


def config_sets_sigma(config: Path | None) -> bool:
    """Whether the config file sets ``[noise] imu_sigma_deg`` itself (not its default)."""
    if config is None:
        return False
    noise = read_toml(Path(config), "config file", ConfigError).get("noise")
    return isinstance(noise, dict) and "imu_sigma_deg" in noise


def model_noise(model_path: Path | None) -> NoiseEntry | None:
    """The ``[noise]`` of a model.toml (None for the nominal wing or a file without one)."""
    return None if model_path is None else read_model_file(model_path).noise


def choose_noise(
    settings: Settings, noise: NoiseEntry | None, mode: str = "auto", *, explicit: bool = False
) -> tuple[Settings, NoiseChoice]:
    """The settings with the chosen IMU σ, and the choice (module doc).

    Parameters
    ----------
    settings : Settings
        The configured settings.
    noise : NoiseEntry or None
        model.toml's ``[noise]``.
    mode : str
        One of :data:`NOISE_MODES`.
    explicit : bool
        The user set the σ (``--imu-sigma-deg`` or the config file).
    """
    check_choice("--noise", mode, NOISE_MODES)
    cfg = settings.noise.imu_sigma_deg
    sig = None if noise is None else noise.angle_sigma
    if sig is None:
        why = "the model has no identified angle noise" if mode != "config" else "--noise config"
        return settings, NoiseChoice(cfg, "config", f"σ = {cfg:g}° configured ({why})")
    ident_deg = math.degrees(sig.value)
    interval = f"{ident_deg:.4g}° [{math.degrees(sig.low):.4g}, {math.degrees(sig.high):.4g}] (95 %)"
    if mode == "config":
        return settings, NoiseChoice(cfg, "config", f"σ = {cfg:g}° configured (--noise config; identified {interval})")
    if mode == "auto" and explicit:
        return settings, NoiseChoice(cfg, "config", f"σ = {cfg:g}° as set by the user (identified {interval})")
    if mode == "auto" and noise is not None and not noise.angle_white:
        return settings, NoiseChoice(
            cfg,
            "config",
            f"σ = {cfg:g}° configured: the identified white σ {interval} is not white at the log's rate (a filtered "
            "or interpolated attitude), so it would understate the noise; --noise identified uses it anyway",
        )
    if mode == "auto" and sig.contains(math.radians(cfg)):
        return settings, NoiseChoice(
            cfg, "config", f"σ = {cfg:g}° configured: inside the identified {interval}, so kept (--noise auto)"
        )
    new = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=ident_deg))
    return new, NoiseChoice(
        ident_deg,
        "identified",
        f"σ = {ident_deg:.6g}° identified from the logs (model.toml [noise]: {interval}; "
        f"configured {cfg:g}°, --noise {mode})",
    )


def noise_markdown(choice: NoiseChoice) -> str:
    """design.md's "Measurement noise" section."""
    return f"## Measurement noise\n\nIMU white noise on the roll angle: {choice.reason}.\n"
