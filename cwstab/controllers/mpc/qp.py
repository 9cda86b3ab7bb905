"""The constrained MPC's QP paths, one per name of :data:`cwstab.registry.QP_BACKENDS`."""

from __future__ import annotations

from collections.abc import Callable

from cwstab.config import MPCSettings
from cwstab.controllers.mpc.law import QPSolver
from cwstab.design.bundle import EstimationMPCDesign


def make_qp_solver(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    """The constrained-MPC QP path named by ``mpc.qp_backend`` (one of :data:`cwstab.registry.QP_BACKENDS`)."""
    return QP_SOLVERS[mpc.qp_backend](design, mpc)


def _cvxpy(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    from cwstab.controllers.mpc.qp_cvxpy import CvxpyQP  # cvxpy is slow to import: only when asked for

    return CvxpyQP(design.qp, solver=mpc.cvxpy_solver)


def _daqp(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    from cwstab.controllers.mpc.qp_daqp import DaqpQP

    return DaqpQP(design.qp)


QP_SOLVERS: dict[str, Callable[[EstimationMPCDesign, MPCSettings], QPSolver]] = {"cvxpy": _cvxpy, "daqp": _daqp}
"""The QP path of each name of :data:`cwstab.registry.QP_BACKENDS` (a test checks they match)."""
