"""Estimation-based MPC: the disturbance observer (an estimator) + feed-forward + MPC that predicts past the delay.

At each sample k, in the order of :mod:`cwstab.estimators.base`, with the observer state
x̂(k) = (θ̂, θ̂', τ̂w) (predictor form, from y up to k−1):

0. the estimator's sensor gate decides whether y(k) may be used; τf ← τf + α (τ̂w − τf);
1. F = Φ z + γ τf (+ γ_r ṙ̂, ramp wind model) with z = (θ̂, θ̂', τm(k−1) … τm(k−n)) the commands already sent;
2. u = first row of −H⁻¹GᵀQc F (unconstrained) or of the QP solution (constrained; on any solver
   failure — an exception, a bad status, a non-finite parameter or result — the explicit law is
   used and counted);
3. τm(k) = guard(u − τf) is sent: finite, within ±τmax, ramped to zero in a declared sensor failure;
4. the estimator advances to x̂(k+1) (measurement update only when y(k) was accepted).
"""

from __future__ import annotations

import math
from typing import Protocol, cast

import numpy as np

from cwstab.controllers.base import EstimatorController
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import mpc_realisation
from cwstab.estimators.base import Estimator
from cwstab.estimators.imu.observer import ImuObserver
from cwstab.estimators.observer import DisturbanceObserver
from cwstab.realisation import Realisation
from cwstab.validate import FloatArray


class QPSolver(Protocol):
    """A constrained-MPC QP path: optimal U (N·m) or None on failure."""

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        """Solve for free response F (rad) and wind estimate (N·m)."""


class EstimationMPC(EstimatorController):
    """Observer + feed-forward + MPC; unconstrained when ``qp`` is None, constrained otherwise.

    Parameters
    ----------
    design : EstimationMPCDesign
        Model, observer, MPC and QP data.
    qp : QPSolver or None
        The QP path of the constrained MPC (e.g. :class:`cwstab.controllers.mpc.qp_cvxpy.CvxpyQP`).
    name : str, optional
        Identifier; defaults to ``mpc_unconstrained`` / ``mpc_constrained``.
    """

    def __init__(self, design: EstimationMPCDesign, qp: QPSolver | None = None, name: str | None = None) -> None:
        # the IMU estimator's gate is a GateSet (one gate per channel) with the SensorGate interface the
        # controller reads (rejected, failures, guard): an Estimator by duck typing
        est = cast(
            Estimator, DisturbanceObserver(design.estimator) if design.sensing is None else ImuObserver(design.sensing)
        )
        super().__init__(est)
        self.design = design
        self.qp = qp
        self.name = name or ("mpc_constrained" if qp is not None else "mpc_unconstrained")
        self._Phi_x = design.mpc.Phi[:, :2]
        self._Phi_b = design.mpc.Phi[:, 2:]
        self._gamma = design.mpc.gamma
        self._k = design.mpc.k_first
        self._gamma_rate = design.mpc.gamma_rate
        self.reset()

    def reset(self) -> None:
        """Zero estimate, empty command buffer, zero counters."""
        super().reset()
        self._fallbacks = 0
        self.last_U: FloatArray | None = None

    @property
    def state_estimate(self) -> FloatArray:
        """Current observer state (θ̂ rad, θ̂' rad/s, τ̂w N·m) — a copy."""
        return self.estimator.x_hat.copy()

    @property
    def qp_fallbacks(self) -> int:
        """Steps on which the QP failed and the saturated explicit law was applied."""
        return self._fallbacks

    def free_response(self) -> FloatArray:
        """F(k) for the current estimate and buffer (rad)."""
        est = self.estimator
        F = self._Phi_x @ est.x_hat[:2] + self._Phi_b @ est.commands + self._gamma * est.tau_w_hat
        if self._gamma_rate is not None:  # ramp wind model: the predicted rest of the wind
            F += self._gamma_rate * est.x_hat[3]
        return F

    def law(self, y: float, accepted: bool) -> float:
        """u(k): the first planned input (N·m); x̂(k) does not depend on y(k)."""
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
        return u

    def _solve_qp(self, F: FloatArray) -> FloatArray | None:
        """The QP's optimal U, or None for a fallback (never raises: this runs in flight)."""
        assert self.qp is not None
        tf = self.estimator.tau_w_hat
        if not (np.all(np.isfinite(F)) and math.isfinite(tf)):
            return None
        try:
            U = self.qp.solve(F, tf)
        except Exception:  # any solver failure is a counted fallback, never a crash
            return None
        if U is None or not np.all(np.isfinite(U)):
            return None
        return U

    def linear_realisation(self) -> Realisation:
        """The explicit law with the observer (no QP, gate or saturation): :func:`cwstab.design.loop.mpc_realisation`.

        The constrained MPC runs this law while no bound is active.
        """
        return mpc_realisation(self.design)
