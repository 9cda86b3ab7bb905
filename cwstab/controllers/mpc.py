"""Estimation-based MPC: wind-torque observer, feed-forward, prediction past the delay.

At each sample k, with the observer state x̂(k) = (θ̂, θ̂', τ̂w) (predictor form, from y up to k−1):

0. the sensor gate decides whether y(k) may be used (cwstab.safety, docs/safety.md);
1. τf ← τf + α (τ̂w − τf)  (optional low-pass of the wind estimate, as in the paper's experiments);
2. F = Φ z + γ τf with z = (θ̂, θ̂', τm(k−1) … τm(k−n)) the commands already sent;
3. u = first row of −H⁻¹GᵀQc F (unconstrained) or of the QP solution (constrained; on any solver
   failure — an exception, a bad status, a non-finite parameter or result — the explicit law is
   used and counted);
4. τm(k) = guard(u − τf) is sent: finite, within ±τmax, ramped to zero in a declared sensor failure;
5. x̂(k+1) = A_a x̂ + B0_a τm(k−kd) + B1_a τm(k−kd−1) + L (y(k) − θ̂), the last term only when
   y(k) was accepted (a rejected reading: predict without the measurement update).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from cwstab.controllers.base import ControllerBase
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.safety import SensorGate
from cwstab.validate import FloatArray


class QPSolver(Protocol):
    """A constrained-MPC QP path: optimal U (N·m) or None on failure."""

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        """Solve for free response F (rad) and wind estimate (N·m)."""


class EstimationMPC(ControllerBase):
    """Observer + feed-forward + MPC; unconstrained when ``qp`` is None, constrained otherwise.

    Parameters
    ----------
    design : EstimationMPCDesign
        Model, observer, MPC and QP data.
    qp : QPSolver or None
        The QP path of the constrained MPC (e.g. :class:`cwstab.controllers.qp_cvxpy.CvxpyQP`).
    name : str, optional
        Identifier; defaults to ``mpc_unconstrained`` / ``mpc_constrained``.
    """

    def __init__(self, design: EstimationMPCDesign, qp: QPSolver | None = None, name: str | None = None) -> None:
        self.design = design
        self.qp = qp
        self.name = name or ("mpc_constrained" if qp is not None else "mpc_unconstrained")
        self.Ts = design.Ts
        dm = design.dm
        self._nb = dm.n_buffer
        self._kd = dm.kd
        self._Aa = design.aug.A
        self._B0 = design.aug.B0
        self._B1 = design.aug.B1
        self._L = design.observer.L
        self._Phi_x = design.mpc.Phi[:, :2]
        self._Phi_b = design.mpc.Phi[:, 2:]
        self._gamma = design.mpc.gamma
        self._k = design.mpc.k_first
        self._tau_max = design.tau_max
        self._alpha = design.wind_alpha
        self.gate = SensorGate(design.gate)
        self.reset()

    def reset(self) -> None:
        """Zero estimate, empty command buffer, zero counters."""
        self._xh = np.zeros(3)
        self._buf = np.zeros(self._nb)  # τm(k−1), τm(k−2), …
        self._tf = 0.0
        self._fallbacks = 0
        self.last_U: FloatArray | None = None
        self.gate.reset()

    @property
    def tau_w_hat(self) -> float:
        """The (filtered) wind-torque estimate fed forward at the last step, N·m."""
        return self._tf

    @property
    def state_estimate(self) -> FloatArray:
        """Current observer state (θ̂ rad, θ̂' rad/s, τ̂w N·m) — a copy."""
        return self._xh.copy()

    @property
    def qp_fallbacks(self) -> int:
        """Steps on which the QP failed and the saturated explicit law was applied."""
        return self._fallbacks

    @property
    def rejected_samples(self) -> int:
        """Roll readings the sensor gate rejected since reset."""
        return self.gate.rejected

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since reset."""
        return self.gate.failures

    def free_response(self) -> FloatArray:
        """F(k) for the current estimate and buffer (rad)."""
        return self._Phi_x @ self._xh[:2] + self._Phi_b @ self._buf + self._gamma * self._tf

    def step(self, y: float) -> float:
        """Measured θ (rad) → torque command (N·m): finite and within ±τmax whatever ``y`` is."""
        xh = self._xh
        y = float(y)
        accepted = self.gate.accept(y, float(xh[0]))
        self._tf += self._alpha * (xh[2] - self._tf)
        F = self.free_response()
        u = float(self._k @ F)
        if self.qp is not None:
            U = self._solve_qp(F)
            if U is None:
                self._fallbacks += 1
                self.last_U = None
            else:
                u = float(U[0])
                self.last_U = U
        tau = self.gate.guard(u - self._tf)
        # observer update with the commands acting over [k, k+1)
        buf = self._buf
        kd = self._kd
        t0 = tau if kd == 0 else buf[kd - 1]
        xn = self._Aa @ xh + self._B0 * t0
        if accepted:
            xn += self._L * (y - xh[0])
        if self._nb > kd:  # fractional delay: the older command still acts early in the interval
            xn += self._B1 * buf[kd]
        if not (math.isfinite(xn[0]) and math.isfinite(xn[1]) and math.isfinite(xn[2])):
            # cannot happen with finite gains and guarded inputs; if it ever does, start over
            # from rest rather than let a NaN latch (the command above was already guarded)
            xn = np.zeros(3)
            self._tf = 0.0
        self._xh = xn
        if self._nb:
            buf[1:] = buf[:-1]
            buf[0] = tau
        return tau

    def _solve_qp(self, F: FloatArray) -> FloatArray | None:
        """The QP's optimal U, or None for a fallback (never raises: this runs in flight)."""
        assert self.qp is not None
        if not (np.all(np.isfinite(F)) and math.isfinite(self._tf)):
            return None
        try:
            U = self.qp.solve(F, self._tf)
        except Exception:  # any solver failure is a counted fallback, never a crash
            return None
        if U is None or not np.all(np.isfinite(U)):
            return None
        return U
