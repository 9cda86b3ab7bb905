"""The controllers cwstab builds, compares and reports, each declared once (and the QP paths they may use).

:data:`CONTROLLERS` is the one list: ``cwstab compare --controller`` choices, the default set of a
comparison, the report's order, line styles and labels all derive from it. A new controller is one
file (its class and a ``build_*`` function taking a :class:`BuildContext`) and one entry here
(docs/architecture.md shows it with ``pid_ff``). Names met in files that are not registered (an older
or newer comparison) are kept by the readers and shown after the registered ones with a default style.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from cwstab.config import MPCSettings
from cwstab.controllers.base import Controller
from cwstab.controllers.context import BuildContext
from cwstab.controllers.mpc import EstimationMPC, QPSolver
from cwstab.controllers.pid import PID
from cwstab.controllers.pid_ff import build_pid_ff
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import DesignError
from cwstab.estimators.design import gate_params
from cwstab.realisation import Realisation


def make_qp_solver(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    """The constrained-MPC QP path named by ``mpc.qp_backend`` (one of :data:`cwstab.registry.QP_BACKENDS`)."""
    return QP_SOLVERS[mpc.qp_backend](design, mpc)


def _cvxpy(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    from cwstab.controllers.qp_cvxpy import CvxpyQP  # cvxpy is slow to import: only when asked for

    return CvxpyQP(design.qp, solver=mpc.cvxpy_solver)


def _daqp(design: EstimationMPCDesign, mpc: MPCSettings) -> QPSolver:
    from cwstab.controllers.qp_daqp import DaqpQP

    return DaqpQP(design.qp)


QP_SOLVERS: dict[str, Callable[[EstimationMPCDesign, MPCSettings], QPSolver]] = {"cvxpy": _cvxpy, "daqp": _daqp}
"""The QP path of each name of :data:`cwstab.registry.QP_BACKENDS` (a test checks they match)."""


def build_pid(ctx: BuildContext) -> Controller:
    """The paper's PID with the ``[pid]`` settings and the gate at its sample time."""
    s = ctx.settings
    return PID(s.pid, s.wing.tau_max_Nm, gate_params(s, s.pid.Ts))


def build_mpc_unconstrained(ctx: BuildContext) -> Controller:
    """The estimation-based MPC, explicit gain, command clipped to ±τmax."""
    return EstimationMPC(ctx.design, None, name="mpc_unconstrained")


def build_mpc_constrained(ctx: BuildContext) -> Controller:
    """The estimation-based MPC with the QP of ``[mpc] qp_backend`` every step."""
    return EstimationMPC(ctx.design, make_qp_solver(ctx.design, ctx.settings.mpc), name="mpc_constrained")


@runtime_checkable
class LinearPart(Protocol):
    """A controller whose law has a linear part (its family's realisation, :mod:`cwstab.realisation`)."""

    def linear_realisation(self) -> Realisation:
        """Inputs ``theta`` and the commands already sent ``tau_m[k-j]``, output ``tau_m``; no saturation, no gate."""


def linear_of(build: Callable[[BuildContext], Controller]) -> Callable[[BuildContext], Realisation]:
    """``ctx -> build(ctx).linear_realisation()``: the linear part of the controller a builder makes."""

    def realise(ctx: BuildContext) -> Realisation:
        c = build(ctx)
        if not isinstance(c, LinearPart):
            raise DesignError(f"{c.name}: the controller has no linear realisation")
        return c.linear_realisation()

    return realise


@dataclass(frozen=True)
class ControllerSpec:
    """One registered controller.

    Attributes
    ----------
    name : str
        Identifier (options, files, report).
    label : str
        Legend label.
    color, linestyle : str
        Matplotlib line style of its curves.
    build : callable
        ``BuildContext -> Controller``.
    c_export : bool
        Whether ``cwstab design`` exports it as C (docs/export.md).
    realise : callable or None
        ``BuildContext -> Realisation``: the linear part of its law (the stability review's and the sweep's loop,
        :func:`cwstab.design.loop.closed_loop`); None when it has none.
    """

    name: str
    label: str
    color: str
    linestyle: str
    build: Callable[[BuildContext], Controller]
    c_export: bool = False
    realise: Callable[[BuildContext], Realisation] | None = None


CONTROLLERS: tuple[ControllerSpec, ...] = (
    ControllerSpec("pid", "PID", "tab:blue", "--", build_pid, realise=linear_of(build_pid)),
    ControllerSpec(
        "pid_ff", "PID + wind feed-forward", "tab:orange", ":", build_pid_ff, realise=linear_of(build_pid_ff)
    ),
    ControllerSpec(
        "mpc_unconstrained", "MPC, unconstrained (clipped)", "tab:green", "-.", build_mpc_unconstrained, True,
        realise=linear_of(build_mpc_unconstrained),
    ),
    # its law is the explicit one while no bound is active: the linear part is the unconstrained MPC's
    ControllerSpec(
        "mpc_constrained", "MPC, constrained", "tab:purple", "-", build_mpc_constrained, True,
        realise=linear_of(build_mpc_unconstrained),
    ),
)  # fmt: skip
"""Every controller, in report order (the paper: PID dashed blue, constrained MPC solid magenta)."""

CONTROLLER_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
"""The registered names, in report order."""


def controller_spec(name: str) -> ControllerSpec | None:
    """The registered controller ``name``, or None."""
    return next((c for c in CONTROLLERS if c.name == name), None)


def linear_realisation(name: str, ctx: BuildContext) -> Realisation:
    """The linear part of registered controller ``name`` built from ``ctx`` (asked of its family's spec)."""
    spec = controller_spec(name)
    if spec is None or spec.realise is None:
        raise DesignError(f"controller {name!r}: no linear realisation is registered")
    return spec.realise(ctx)


def controller_order(found: list[str] | tuple[str, ...]) -> list[str]:
    """``found`` in registry order, names not registered kept after them in their order of appearance."""
    uniq = list(dict.fromkeys(found))
    return [n for n in CONTROLLER_NAMES if n in uniq] + [n for n in uniq if n not in CONTROLLER_NAMES]
