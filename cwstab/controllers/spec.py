"""What a controller family declares about itself: :class:`ControllerSpec` (its family folder's ``__init__`` makes one).

The rest of the house asks a spec (its builders and flags) instead of matching controller names:
the comparison builds with :attr:`ControllerSpec.build`, the batched engine with :attr:`ControllerSpec.batch`,
the stability review and the sweep take :attr:`ControllerSpec.realise`, the C export and its verification
read :attr:`ControllerSpec.c_export` and :attr:`ControllerSpec.qp`, the report and the torque study
:attr:`ControllerSpec.paper_role`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from cwstab.controllers.base import Controller
from cwstab.controllers.context import BuildContext
from cwstab.errors import DesignError
from cwstab.realisation import Realisation
from cwstab.validate import FloatArray, IntArray


class BatchController(Protocol):
    """A family's batched law (``controllers/<family>/batch.py``): N rows at once, what the batched engine runs."""

    name: str
    n: int
    """Rows."""
    Ts: float
    """Sample time, s."""
    qp_solves: int
    """QP solves over all rows since reset."""

    @property
    def qp_fallbacks(self) -> IntArray:
        """QP fallbacks per row since reset."""

    @property
    def rejected(self) -> IntArray:
        """Readings rejected per row since reset."""

    @property
    def failures(self) -> IntArray:
        """Declared sensor failures per row since reset."""

    @property
    def tau_w_hat(self) -> FloatArray:
        """The wind-torque estimates fed forward at the last step, N·m (NaN without an estimator)."""

    def reset(self) -> None:
        """Zero every row's state and counters."""

    def step(self, y: FloatArray) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,))."""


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
    """One registered controller (a family folder's spec; :data:`cwstab.controllers.registry.CONTROLLERS`).

    Attributes
    ----------
    name : str
        Identifier (options, files, report).
    label : str
        Legend label.
    color, linestyle : str
        Matplotlib line style of its curves.
    build : callable
        ``BuildContext -> Controller``: the single-run law.
    batch : callable or None
        ``(BuildContext, n) -> BatchController``: the same law for n rows (the batched engine); None: not batched.
    realise : callable or None
        ``BuildContext -> Realisation``: the linear part of its law (the stability review's and the sweep's loop,
        :func:`cwstab.design.loop.closed_loop`); None when it has none.
    c_export : bool
        Whether ``cwstab design`` exports it as C (docs/export.md); its C variant is named after it.
    qp : bool
        Whether it solves the constrained QP every step (its C variant is the constrained one).
    uses_model : bool
        Whether it is designed on the roll model (its delay and sample time are checked before it is built).
    paper_role : str
        ``"baseline"`` (the paper's PID), ``"clipped"`` (the unconstrained MPC the paper compares with),
        ``"proposed"`` (the paper's constrained MPC) or ``""``: the report's claims ask the registry by role.
    """

    name: str
    label: str
    color: str
    linestyle: str
    build: Callable[[BuildContext], Controller]
    batch: Callable[[BuildContext, int], BatchController] | None = None
    realise: Callable[[BuildContext], Realisation] | None = None
    c_export: bool = False
    qp: bool = False
    uses_model: bool = True
    paper_role: str = ""
