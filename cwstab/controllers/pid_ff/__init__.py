"""The PID + wind feed-forward family: the scalar law (:mod:`.law`), its batched form (:mod:`.batch`), its
realisation (:meth:`PIDFeedForward.linear_realisation`), behind :data:`SPEC`. Python only: no C variant."""

from __future__ import annotations

import math

from cwstab.controllers.context import BuildContext
from cwstab.controllers.pid_ff.batch import BatchPIDFF
from cwstab.controllers.pid_ff.law import PIDFeedForward, build_pid_ff
from cwstab.controllers.spec import ControllerSpec, linear_of
from cwstab.errors import ConfigError

__all__ = ["SPEC", "BatchPIDFF", "PIDFeedForward", "build_pid_ff", "build_pid_ff_batch"]


def build_pid_ff_batch(ctx: BuildContext, n: int) -> BatchPIDFF:
    """:func:`build_pid_ff` for ``n`` rows; the batched engine runs the MPC design's observer (pid.Ts = mpc.Ts)."""
    s = ctx.settings
    if not math.isclose(s.pid.Ts, s.mpc.Ts, rel_tol=0.0, abs_tol=1e-12):
        raise ConfigError(f"{SPEC.name}: the batched engine needs pid.Ts = mpc.Ts (it runs the MPC design's observer)")
    return BatchPIDFF(ctx.design, s.pid, n)


SPEC = ControllerSpec(
    "pid_ff", "PID + wind feed-forward", "tab:orange", ":", build_pid_ff, batch=build_pid_ff_batch,
    realise=linear_of(build_pid_ff),
)  # fmt: skip
"""The PID with the observer's wind feed-forward (dotted orange)."""
