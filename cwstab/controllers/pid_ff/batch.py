"""The PID + wind feed-forward for N rows at once: the batched observer with the one ``pid_ff`` law
(:class:`cwstab.controllers.pid_ff.law.FeedForwardLaw`) on N rows."""

from __future__ import annotations

import math

from cwstab.config import PIDSettings
from cwstab.controllers.mpc.batch import BatchMPC
from cwstab.controllers.pid.batch import BatchPID
from cwstab.controllers.pid_ff.law import FeedForwardLaw
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.safety import GateParams
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchPIDFF(BatchMPC, FeedForwardLaw[FloatArray, BoolArray, IntArray]):
    """``pid_ff`` for N rows: the MPC design's batched observer and :class:`FeedForwardLaw` on N rows.

    The observer's gate decides; a rejected reading holds the PID's output and state; the command is
    ``guard(CO − τf)`` (the observer's step). Needs ``pid.Ts == mpc.Ts`` (the observer is the MPC design's).
    """

    pid: BatchPID

    def __init__(self, design: EstimationMPCDesign, pid: PIDSettings, n: int) -> None:
        tau_max = design.tau_max
        self.pid = BatchPID(pid, tau_max, GateParams(math.inf, 0.0, 0, 0, 2**62, 0.0, tau_max), n)
        super().__init__(design, n, constrained=False)
        self.name = "pid_ff"

    def reset(self) -> None:
        """Observer and PID state zeroed, gate cleared."""
        super().reset()
        self._reset_law()

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        """The PID's output before the feed-forward (N·m): :meth:`FeedForwardLaw._ff_law` with the observer's gate."""
        return self._ff_law(y, acc, self.gate.failures)
