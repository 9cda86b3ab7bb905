"""Build the named controllers of a comparison from a model and settings."""

from __future__ import annotations

from collections.abc import Sequence

from cwstab.config import MPCSettings, Settings
from cwstab.controllers.base import Controller
from cwstab.controllers.mpc import EstimationMPC, QPSolver
from cwstab.controllers.pid import PID
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc, gate_params
from cwstab.errors import ConfigError
from cwstab.model import RollModel

CONTROLLER_NAMES = ("pid", "mpc_unconstrained", "mpc_constrained")
"""The controllers cwstab compares, in report order."""


def make_qp_solver(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    """The constrained-MPC QP path named by ``mpc.qp_backend`` (``"cvxpy"`` or ``"daqp"``)."""
    if mpc.qp_backend == "daqp":
        from cwstab.controllers.qp_daqp import DaqpQP

        daqp_path: QPSolver = DaqpQP(design.qp)
        return daqp_path
    from cwstab.controllers.qp_cvxpy import CvxpyQP

    return CvxpyQP(design.qp, solver=mpc.cvxpy_solver)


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
        Subset of :data:`CONTROLLER_NAMES`; all by default.
    """
    wanted = list(names) if names else list(CONTROLLER_NAMES)
    for n in wanted:
        if n not in CONTROLLER_NAMES:
            raise ConfigError(f"controller {n!r}: unknown (expected one of {', '.join(CONTROLLER_NAMES)})")
    out: dict[str, Controller] = {}
    design = None
    for n in wanted:
        if n == "pid":
            out[n] = PID(settings.pid, settings.wing.tau_max_Nm, gate_params(settings, settings.pid.Ts))
            continue
        if design is None:
            design = design_estimation_mpc(model, settings)
        qp = make_qp_solver(design, settings.mpc) if n == "mpc_constrained" else None
        out[n] = EstimationMPC(design, qp, name=n)
    return out
