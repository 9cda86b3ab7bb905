"""The estimation-based MPC for N rows at once: the one law (:class:`cwstab.controllers.mpc.law.MPCLaw`) and the one
observer (:class:`cwstab.estimators.observer.BatchObserver`, or the IMU estimator) on N rows, the batched engine's
form of :class:`cwstab.controllers.mpc.law.EstimationMPC`."""

from __future__ import annotations

from typing import Any

from cwstab.controllers.batch_gate import BatchGate, GateCounters
from cwstab.controllers.mpc.law import MPCLaw
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.estimators.imu.batch import BatchImuObserver
from cwstab.estimators.observer import BatchObserver, BatchOps
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchMPC(GateCounters, MPCLaw[FloatArray, BoolArray, IntArray]):
    """:class:`cwstab.controllers.mpc.law.EstimationMPC` for N rows (one design, one observer state per row).

    Parameters
    ----------
    design : EstimationMPCDesign
        The shared design.
    n : int
        Rows.
    constrained : bool
        Solve the QP (DAQP) where a bound is active; otherwise the explicit law.
    """

    def __init__(self, design: EstimationMPCDesign, n: int, constrained: bool = False) -> None:
        self.design = design
        self.n = n
        self.ops = BatchOps(n)
        self.Ts = design.Ts
        self.name = "mpc_constrained" if constrained else "mpc_unconstrained"
        self.constrained = constrained
        qp = None
        if constrained:
            from cwstab.controllers.mpc.qp_daqp import DaqpQP

            qp = DaqpQP(design.qp)
        self._setup_mpc(design, qp, screen=True)
        # [observer] sensors = "all": the IMU estimator (its own gates) replaces the angle observer
        self._est = None if design.sensing is None else BatchImuObserver(design.sensing, n)
        self._obs = BatchObserver(design.estimator, n) if self._est is None else None
        self.channels: tuple[str, ...] = () if self._est is None else self._est.channels
        src: Any = self._obs if self._est is None else self._est
        self.gate: BatchGate = src.gate
        self.reset()

    def reset(self) -> None:
        """Zero estimates, empty command buffers, zero counters."""
        self._reset_mpc()
        src: Any = self._obs if self._est is None else self._est
        src.reset()
        self._xh, self._buf, self._tf = src.xh, src.buf, src.tf

    @property
    def qp_fallbacks(self) -> IntArray:
        """Steps per row on which the QP failed and the explicit law was applied."""
        out: IntArray = self._fallbacks
        return out

    def sense(self, block: FloatArray) -> None:
        """The rows' IMU samples of the last period, ``(ratio, channels, N)`` (the IMU estimator; else ignored)."""
        if self._est is not None:
            self._est.sense(block)

    @property
    def tau_w_hat(self) -> FloatArray:
        """The (filtered) wind-torque estimates fed forward at the last step, N·m."""
        return self._tf if self._obs is None else self._obs.tf

    def _state(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self._xh, self._buf, self._tf

    def _free_response(self) -> FloatArray:
        """F, ``(Np, N)`` (:meth:`~cwstab.controllers.mpc.law.MPCLaw.free_response`)."""
        return self.free_response()

    def step(self, y: FloatArray) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,))."""
        if self._est is not None:
            return self._step_imu(y)
        obs = self._obs
        assert obs is not None
        acc = obs.observe(y)
        self._xh, self._buf, self._tf = obs.xh, obs.buf, obs.tf
        tau = obs.guard(self._law(y, acc) - obs.tf)
        obs.update(tau)
        return tau

    def _step_imu(self, y: FloatArray) -> FloatArray:
        """The step with the IMU estimator, in the order of :mod:`cwstab.estimators.base`."""
        est = self._est
        assert est is not None
        acc = est.observe()
        self._xh, self._buf, self._tf = est.xh, est.buf, est.tf
        tau = est.guard(self._law(y, acc) - est.tf)
        est.update(tau)
        return tau

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        """The command before feed-forward and guard, N·m (the MPC plan's first move; ``pid_ff``: its PID's)."""
        return self._plan()
