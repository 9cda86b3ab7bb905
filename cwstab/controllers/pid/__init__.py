"""The paper's PID family: the scalar law (:mod:`.law`), its batched form (:mod:`.batch`), its realisation
(:meth:`PID.linear_realisation`), behind :data:`SPEC`. Python only: no C variant."""

from __future__ import annotations

from cwstab.controllers.base import Controller
from cwstab.controllers.context import BuildContext
from cwstab.controllers.pid.batch import BatchPID
from cwstab.controllers.pid.law import PID
from cwstab.controllers.spec import ControllerSpec, linear_of
from cwstab.estimators.design import gate_params

__all__ = ["PID", "SPEC", "BatchPID", "build_pid", "build_pid_batch"]


def build_pid(ctx: BuildContext) -> Controller:
    """The paper's PID with the ``[pid]`` settings and the gate at its sample time."""
    s = ctx.settings
    return PID(s.pid, s.wing.tau_max_Nm, gate_params(s, s.pid.Ts))


def build_pid_batch(ctx: BuildContext, n: int) -> BatchPID:
    """:func:`build_pid` for ``n`` rows (the batched engine)."""
    s = ctx.settings
    return BatchPID(s.pid, s.wing.tau_max_Nm, gate_params(s, s.pid.Ts), n)


SPEC = ControllerSpec(
    "pid", "PID", "tab:blue", "--", build_pid, batch=build_pid_batch, realise=linear_of(build_pid),
    uses_model=False, paper_role="baseline",
)  # fmt: skip
"""The PID: the paper's baseline (dashed blue)."""
