"""The PID + wind feed-forward for N rows at once (the batched engine's form of
:class:`cwstab.controllers.pid_ff.law.PIDFeedForward`)."""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import PIDSettings
from cwstab.controllers.mpc.batch import BatchMPC
from cwstab.controllers.pid.batch import BatchPID
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.safety import GateParams
from cwstab.validate import BoolArray, FloatArray


class BatchPIDFF(BatchMPC):
    """:class:`cwstab.controllers.pid_ff.law.PIDFeedForward` for N rows: the PID law, the MPC design's observer.

    The observer's gate decides; a rejected reading holds the PID's output and state; the command is
    ``guard(CO − τf)``. Needs ``pid.Ts == mpc.Ts`` (the observer is the MPC design's).
    """

    def __init__(self, design: EstimationMPCDesign, pid: PIDSettings, n: int) -> None:
        tau_max = design.tau_max
        self.pid = BatchPID(pid, tau_max, GateParams(math.inf, 0.0, 0, 0, 2**62, 0.0, tau_max), n)
        super().__init__(design, n, constrained=False)
        self.name = "pid_ff"

    def reset(self) -> None:
        """Observer and PID state zeroed, gate cleared."""
        super().reset()
        self.pid.reset()
        self._failures_seen = np.zeros(self.n, dtype=np.int64)

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        # the first accepted reading after a declared failure restarts the PID's integral (as the scalar pid_ff)
        fresh = acc & (self.gate.failures > self._failures_seen)
        if fresh.any():
            self.pid._integral = np.where(fresh, 0.0, self.pid._integral)
            self._failures_seen = np.where(acc, self.gate.failures, self._failures_seen)
        return self.pid.step(y, accept=acc)
