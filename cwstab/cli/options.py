"""Options and helpers shared by several commands (defined once, used everywhere).

Nothing here imports more than typer and :mod:`cwstab.registry` at import time: ``cwstab --help`` and
``cwstab <cmd> --help`` build every command's options, so the library (numpy, scipy, cvxpy, dask ...)
is imported inside the command functions only. The config defaults quoted in help texts are in
:data:`CONFIG_DEFAULTS` (a test checks them against :class:`cwstab.config.Settings`).
"""

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cwstab.controllers.names import SWEEP_DEFAULT

if TYPE_CHECKING:
    from cwstab.config import Settings
    from cwstab.model import RollModel

__all__ = [
    "CONFIG_DEFAULTS",
    "ConfigOpt",
    "DelayOpt",
    "TauMaxOpt",
    "cfg_default",
    "deprecated",
    "examples",
    "load_cli_model",
    "model_option",
    "settings_with",
]

CONFIG_DEFAULTS: dict[str, object] = {
    "wing.tau_max_Nm": 800.0,
    "noise.imu_sigma_deg": 0.1,
    "sweep.samples": 1000,
    "sweep.seed": 0,
    "sweep.source": "covariance",
    "sweep.chunk_size": 2500,
    "sweep.workers": 0,
    "sweep.scenarios": ("step_15lb", "step_30lb", "turbulence"),
    "sweep.controllers": SWEEP_DEFAULT,
    "sim.plant": "simple",
}
"""The ``section.key`` defaults of :class:`cwstab.config.Settings` the help texts quote."""


def cfg_default(key: str, unit: str = "") -> str:
    """``"default: VALUE UNIT from the config's section.key"`` for a help text."""
    value = CONFIG_DEFAULTS[key]
    if isinstance(value, tuple):
        shown = ", ".join(map(str, value))
    else:
        shown = f"{value:g}" if isinstance(value, float) else str(value)
    return f"default: {shown}{' ' + unit if unit else ''}, the config's {key}"


def examples(*lines: str) -> str:
    """A command's epilog: ``Examples:`` and its command lines, kept unwrapped by click (``\\b``)."""
    return "Examples:\n\n\b\n" + "\n".join(f"  {line}" for line in lines)


def deprecated(old: str, new: str) -> None:
    """One line on stderr: ``old`` still works but is spelt ``new`` now."""
    print(f"cwstab: warning: {old} is deprecated; use {new}", file=sys.stderr)


ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        help="Settings TOML, one table per section (docs/cli.md); unknown keys are errors "
        "(default: built-in settings).",
        show_default=False,
    ),
]
DelayOpt = Annotated[
    float | None,
    typer.Option(
        "--delay",
        help="Input delay Td, s (overrides the model's; needed if it has none; default: the model's Td).",
        show_default=False,
    ),
]
TauMaxOpt = Annotated[
    float | None,
    typer.Option(
        "--tau-max",
        help=f"Motor torque limit τmax, N·m (overrides the config; {cfg_default('wing.tau_max_Nm', 'N·m')}).",
        show_default=False,
    ),
]


def model_option(what: str) -> Any:
    """The ``--model`` option: a model.toml, ``what`` it is used for; the nominal wing by default."""
    return typer.Option("--model", help=f"model.toml {what} (default: the nominal wing).", show_default=False)


def load_cli_model(model_path: Path | None, delay: float | None) -> "tuple[RollModel, str]":
    """The design model and its source description (:func:`cwstab.steps.inputs.load_model`)."""
    from cwstab.steps.inputs import load_model

    return load_model(model_path, delay)


def settings_with(config: Path | None, tau_max: float | None = None) -> "Settings":
    """The settings of ``--config`` with a ``--tau-max`` override applied (validated)."""
    from cwstab.config import load_settings, with_tau_max

    return with_tau_max(load_settings(config), tau_max)
