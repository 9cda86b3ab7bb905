"""The estimation-based MPC family: the scalar law (:mod:`.law`), its batched form (:mod:`.batch`), its
realisation (:meth:`EstimationMPC.linear_realisation`), its QP paths (:mod:`.qp`) and its C variants
(the export's explicit and constrained builds), behind :data:`SPECS`: the unconstrained (clipped) and the
constrained MPC, the same design with and without the QP."""

from __future__ import annotations

from cwstab.controllers.base import Controller
from cwstab.controllers.context import BuildContext
from cwstab.controllers.mpc.batch import BatchMPC
from cwstab.controllers.mpc.law import EstimationMPC, QPSolver
from cwstab.controllers.mpc.qp import QP_SOLVERS, make_qp_solver
from cwstab.controllers.spec import ControllerSpec, linear_of

__all__ = [
    "CONSTRAINED",
    "QP_SOLVERS",
    "SPECS",
    "UNCONSTRAINED",
    "BatchMPC",
    "EstimationMPC",
    "QPSolver",
    "build_mpc_constrained",
    "build_mpc_unconstrained",
    "make_qp_solver",
]


def build_mpc_unconstrained(ctx: BuildContext) -> Controller:
    """The estimation-based MPC, explicit gain, command clipped to ±τmax."""
    return EstimationMPC(ctx.design, None, name=UNCONSTRAINED.name)


def build_mpc_constrained(ctx: BuildContext) -> Controller:
    """The estimation-based MPC with the QP of ``[mpc] qp_backend`` every step."""
    return EstimationMPC(ctx.design, make_qp_solver(ctx.design, ctx.settings.mpc), name=CONSTRAINED.name)


def _batch_unconstrained(ctx: BuildContext, n: int) -> BatchMPC:
    return BatchMPC(ctx.design, n, constrained=False)


def _batch_constrained(ctx: BuildContext, n: int) -> BatchMPC:
    return BatchMPC(ctx.design, n, constrained=True)  # DAQP where a bound is active


UNCONSTRAINED = ControllerSpec(
    "mpc_unconstrained", "MPC, unconstrained (clipped)", "tab:green", "-.", build_mpc_unconstrained,
    batch=_batch_unconstrained, realise=linear_of(build_mpc_unconstrained), c_export=True,
    paper_role="clipped",
)  # fmt: skip
"""The explicit MPC law, clipped to ±τmax (dash-dotted green)."""

# its law is the explicit one while no bound is active: the linear part is the unconstrained MPC's
CONSTRAINED = ControllerSpec(
    "mpc_constrained", "MPC, constrained", "tab:purple", "-", build_mpc_constrained,
    batch=_batch_constrained, realise=linear_of(build_mpc_unconstrained), c_export=True, qp=True,
    paper_role="proposed",
)  # fmt: skip
"""The MPC with its QP every step: the paper's proposed controller (solid)."""

SPECS = (UNCONSTRAINED, CONSTRAINED)
"""The family's two registered controllers, in report order."""
