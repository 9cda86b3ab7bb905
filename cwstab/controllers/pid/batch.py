"""The PID for N rows at once: :class:`cwstab.controllers.pid.law.PIDLaw` on numpy arrays (the batched engine's)."""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import PIDSettings
from cwstab.controllers.batch_gate import BatchGate, GateCounters
from cwstab.controllers.pid.law import PIDLaw
from cwstab.safety import ArrayOps, GateParams
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchPID(GateCounters, PIDLaw[FloatArray, BoolArray, IntArray]):
    """The PID for N rows (same gains, one state per row): the single run's law, the same lines.

    Parameters
    ----------
    settings : PIDSettings
        Gains, sample time and filter.
    tau_max : float
        Actuation limit, N·m.
    gate : GateParams
        The sensor gate's numbers.
    n : int
        Rows.
    """

    gate: BatchGate

    def __init__(self, settings: PIDSettings, tau_max: float, gate: GateParams, n: int) -> None:
        self.n = n
        self.ops = ArrayOps(n)
        self._setup(settings, tau_max)
        self.gate = BatchGate(gate, n)
        self.reset()

    def reset(self) -> None:
        """Zero filter, integral and derivative history; no QP."""
        super().reset()
        self.qp_fallbacks = np.zeros(self.n, dtype=np.int64)
        self.qp_solves = 0

    @property
    def tau_w_hat(self) -> FloatArray:
        """No wind estimate: NaN."""
        return np.full(self.n, math.nan)

    def step(self, y: FloatArray, accept: BoolArray | None = None) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,)).

        ``accept`` replaces this PID's own gate decision (``pid_ff``: the estimator's gate decides).
        """
        return self._law(y, accept)
