"""Build the named controllers of a comparison from a model and settings, or from a given design."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from cwstab.config import Settings
from cwstab.controllers.base import Controller
from cwstab.controllers.context import BuildContext
from cwstab.controllers.registry import CONTROLLER_NAMES, controller_spec, make_qp_solver
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.ranges import check_model_for_settings

__all__ = [
    "CONTROLLER_NAMES",
    "build_controllers",
    "check_controller_names",
    "controllers_from_design",
    "make_qp_solver",
]


def check_controller_names(names: Sequence[str] | None, what: str = "controller") -> list[str]:
    """The names asked for (all registered ones by default); an unknown one is a ConfigError listing the known."""
    wanted = list(names) if names else list(CONTROLLER_NAMES)
    for n in wanted:
        if controller_spec(n) is None:
            raise ConfigError(f"{what} {n!r}: unknown (expected one of {', '.join(CONTROLLER_NAMES)})")
    return wanted


def _build(ctx: BuildContext, names: Sequence[str] | None) -> dict[str, Controller]:
    wanted = check_controller_names(names)
    s = ctx.settings
    # the model must make sense at the controllers' sample times before anything is designed (cwstab.ranges)
    specs = [controller_spec(n) for n in wanted]
    delay = any(spec is not None and spec.uses_model for spec in specs)
    check_model_for_settings(ctx.model, s, Ts=min(s.mpc.Ts, s.pid.Ts), delay=delay)
    out: dict[str, Controller] = {}
    for n, spec in zip(wanted, specs, strict=True):
        assert spec is not None
        out[n] = spec.build(ctx)
    return out


def build_controllers(
    model: RollModel, settings: Settings, names: Sequence[str] | None = None
) -> dict[str, Controller]:
    """Controllers designed on ``model`` with ``settings``, keyed by name, in the order asked.

    Parameters
    ----------
    model : RollModel
        The design model (the plant they run against may differ).
    settings : Settings
        All settings; ``settings.mpc.qp_backend`` picks the constrained MPC's QP path.
    names : sequence of str, optional
        Names of :data:`cwstab.controllers.registry.CONTROLLERS`; all by default.
    """
    return _build(BuildContext(model, settings), names)


def controllers_from_design(
    design: EstimationMPCDesign,
    settings: Settings,
    names: Sequence[str] | None = None,
    design_dir: Path | None = None,
) -> dict[str, Controller]:
    """Controllers running exactly the gains of ``design`` (e.g. read from design.json), keyed by name.

    This is the design-directory factory of ``cwstab compare --design DIR``; a controller that is not
    built from the MPC design (the PID) takes its gains from ``settings`` (design.json stores them).
    ``design_dir`` (where design.json was read from) reaches the builders through
    :class:`~cwstab.controllers.context.BuildContext`, for controllers that run the exported C.
    """
    return _build(BuildContext(design.model, settings, design, design_dir), names)
