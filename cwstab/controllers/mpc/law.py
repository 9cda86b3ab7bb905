"""Estimation-based MPC: the disturbance observer (an estimator) + feed-forward + MPC that predicts past the delay.

At each sample k, in the order of :mod:`cwstab.estimators.base`, with the observer state
x̂(k) = (θ̂, θ̂', τ̂w) (predictor form, from y up to k−1):

0. the estimator's sensor gate decides whether y(k) may be used; τf ← τf + α (τ̂w − τf);
1. F = Φ z + γ τf (+ Γ_w x̂[3:], the wind states after the torque) with z = (θ̂, θ̂', τm(k−1) … τm(k−n)) the
   commands already sent;
2. u = first row of −H⁻¹GᵀQc F (unconstrained) or of the QP solution (constrained; on any solver
   failure — an exception, a bad status, a non-finite parameter or result — the explicit law is
   used and counted);
3. τm(k) = guard(u − τf) is sent: finite, within ±τmax, ramped to zero in a declared sensor failure;
4. the estimator advances to x̂(k+1) (measurement update only when y(k) was accepted).

One implementation (issue 18): :class:`MPCLaw` is steps 1–2, written once over an ``ops`` namespace
(:class:`cwstab.estimators.observer.SingleOps` for one plant, :class:`~cwstab.estimators.observer.BatchOps` for N
rows); :class:`EstimationMPC` is it on one plant (the :class:`~cwstab.controllers.base.Controller`),
:class:`cwstab.controllers.mpc.batch.BatchMPC` on N rows. The explicit law is computed in its state-feedback form
``u = (kΦ) z + (kγ) τf (+ (kΓ_w) x̂[3:])`` (:attr:`cwstab.design.mpc.MPCDesign.gain_z`), the same law as ``k·F``
summed in another order (1e-15 relative on the compare runs) and without the Np-row free response, which only the
QP needs. The one plant is not the N = 1 array form because numpy on one-element arrays costs about 6 times the
float form per MPC step (10 against 64 µs unconstrained, 48 against 272 µs with DAQP, ``bench/bench_law_step.py``;
docs/architecture.md), and every single-run step is timed and reported.
"""

from __future__ import annotations

from typing import Any, Generic, Protocol, cast

import numpy as np

from cwstab.controllers.base import EstimatorController
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import mpc_realisation
from cwstab.estimators.base import Estimator
from cwstab.estimators.imu.observer import ImuObserver
from cwstab.estimators.observer import DisturbanceObserver, SingleOps
from cwstab.realisation import Realisation
from cwstab.safety import B, C, F
from cwstab.validate import FloatArray

QP_MARGIN = 1e-9
"""Scaled slack by which the unconstrained plan must keep inside every bound for the batched law to skip the QP."""


class QPSolver(Protocol):
    """A constrained-MPC QP path: optimal U (N·m) or None on failure."""

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        """Solve for free response F (rad) and wind estimate (N·m)."""


class MPCLaw(Generic[F, B, C]):
    """The MPC's command before feed-forward and guard — the one implementation, for one plant or N rows.

    Reads the estimator's state through :meth:`_state` (``x̂`` ``(na,)`` or ``(na, N)``, the command history,
    ``τf``). Without a QP the explicit law; with one, the QP's first move (counted fallbacks to the explicit law on a
    non-finite free response or wind estimate, a solver exception, a failed or non-finite solve).

    ``screen`` (the batched engine's): solve only the rows whose unconstrained plan touches a bound (within
    :data:`QP_MARGIN`; elsewhere the QP's optimum is the explicit plan). The single run solves every step: that is
    the exported C controller's sequence (DAQP warm-started from every step's working set, the iteration counts the
    QP bound records), and cvxpy's optimum is only within 1e-7·τmax of the explicit plan.
    """

    ops: Any
    design: EstimationMPCDesign

    def _setup_mpc(self, design: EstimationMPCDesign, qp: QPSolver | None, screen: bool) -> None:
        o, mpc = self.ops, design.mpc
        self._nz = design.dm.n_buffer
        self._Phi = mpc.Phi
        self._gamma = o.col(mpc.gamma)
        # the wind states after the torque (x̂[3:]: the ramp's rate), one prediction column and law gain each
        self._gamma_wind = [] if mpc.gamma_wind is None else [o.col(np.ascontiguousarray(g)) for g in mpc.gamma_wind.T]
        self._gz, self._gw, self._k_wind = mpc.gain_z, mpc.gain_w, [float(g) for g in mpc.gain_wind]
        self._qp_path = qp
        self._screen = screen
        # the unconstrained plan's free moves (one per block of U = T w; every move without blocking)
        self._Kf = mpc.K_full[np.argmax(mpc.blocking, axis=0)]

    def _reset_mpc(self) -> None:
        self._fallbacks: Any = self.ops.full(0, int)
        self.qp_solves = 0
        """QPs handed to the solver since reset."""
        self.last_U: FloatArray | None = None
        """The last successful QP solution (N·m; None after a fallback or without a QP)."""

    def _state(self) -> tuple[FloatArray, FloatArray, F]:
        """``(x̂, command history, τf)`` the law reads at this sample."""
        raise NotImplementedError

    def free_response(self) -> FloatArray:
        """F(k) for the current estimate and buffer (rad), ``(Np,)`` or ``(Np, N)``: ``Φ z + γ τf (+ Γ_w x̂[3:])``."""
        xh, buf, tf = self._state()
        return self._free(np.concatenate((xh[:2], buf[: self._nz])), xh, tf)

    def _free(self, z: FloatArray, xh: FloatArray, tf: F) -> FloatArray:
        """F from z = (θ̂, θ̂', τm(k−1) … τm(k−n)), x̂ and τf."""
        fr: FloatArray = self.ops.matvec(self._Phi, z) + self._gamma * tf
        for j, g in enumerate(self._gamma_wind):  # the wind states after the torque: the predicted rest of the wind
            fr += g * xh[3 + j]
        return fr

    def _plan(self) -> F:
        """u(k): the first planned move (N·m); x̂(k) does not depend on y(k).

        The explicit law ``k·F`` is computed in its state-feedback form ``(kΦ) z + (kγ) τf (+ (kΓ_w) x̂[3:])``.
        """
        xh, buf, tf = self._state()
        z = np.concatenate((xh[:2], buf[: self._nz]))  # the estimate and the commands already sent
        u: F = self.ops.dot(self._gz, z) + self._gw * tf
        for j, g in enumerate(self._k_wind):
            u = u + g * xh[3 + j]
        if self._qp_path is None:
            return u
        return self._constrained(self._free(z, xh, tf), u, tf)

    def _inside(self, free: FloatArray, tf: Any, finite: Any) -> Any:
        """Whether the unconstrained plan keeps :data:`QP_MARGIN` inside every bound (then it is the QP's optimum)."""
        qp = self.design.qp
        Fz = np.where(finite, free, 0.0)
        v = self.ops.matvec(self._Kf, Fz) / qp.tau_max
        lb = -1.0 + tf / qp.tau_max
        ub = 1.0 + tf / qp.tau_max
        yn = self.ops.matvec(qp.Gn, v) + Fz[: qp.n_c] / qp.theta_max  # the constrained outputs
        return (
            np.all(v >= lb + QP_MARGIN, axis=0)
            & np.all(v <= ub - QP_MARGIN, axis=0)
            & np.all(np.abs(yn) <= 1.0 - QP_MARGIN, axis=0)
        )

    def _constrained(self, free: FloatArray, u: F, tf: F) -> F:
        """The QP's first move where it is solved (counted fallbacks to ``u``, the explicit law), N·m."""
        o = self.ops
        finite = np.isfinite(free).all(axis=0) & o.isfinite(tf)  # per row (a numpy bool for one plant)
        self._fallbacks = self._fallbacks + (finite ^ True)
        self.last_U = None
        todo = finite & (self._inside(free, tf, finite) ^ True) if self._screen else finite
        rows = o.flatnonzero(todo)
        if not rows:
            return u
        assert self._qp_path is not None
        u = o.copy(u)
        for i in rows:
            self.qp_solves += 1
            try:
                U = self._qp_path.solve(o.column(free, i), o.item(tf, i))
            except Exception:  # a solver failure is a counted fallback, never a crash (this runs in flight)
                U = None
            if U is None or not np.all(np.isfinite(U)):
                self._fallbacks = o.bump(self._fallbacks, i)
            else:
                u = o.put(u, i, float(U[0]))
                self.last_U = U
        out: F = u
        return out


class EstimationMPC(EstimatorController, MPCLaw[float, bool, int]):
    """Observer + feed-forward + MPC of one plant; unconstrained when ``qp`` is None, constrained otherwise.

    :class:`MPCLaw` on :class:`~cwstab.estimators.observer.SingleOps` with the angle observer
    (:class:`~cwstab.estimators.observer.DisturbanceObserver`) or the IMU estimator.

    Parameters
    ----------
    design : EstimationMPCDesign
        Model, observer, MPC and QP data.
    qp : QPSolver or None
        The QP path of the constrained MPC (e.g. :class:`cwstab.controllers.mpc.qp_cvxpy.CvxpyQP`), solved every step.
    name : str, optional
        Identifier; defaults to ``mpc_unconstrained`` / ``mpc_constrained``.
    """

    ops = SingleOps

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
        self._setup_mpc(design, qp, screen=False)
        self.reset()

    def reset(self) -> None:
        """Zero estimate, empty command buffer, zero counters."""
        super().reset()
        self._reset_mpc()

    def _state(self) -> tuple[FloatArray, FloatArray, float]:
        est = self.estimator
        return est.x_hat, est.commands, est.tau_w_hat

    @property
    def state_estimate(self) -> FloatArray:
        """Current observer state (θ̂ rad, θ̂' rad/s, τ̂w N·m) — a copy."""
        return self.estimator.x_hat.copy()

    @property
    def qp_fallbacks(self) -> int:
        """Steps on which the QP failed and the saturated explicit law was applied."""
        return int(self._fallbacks)

    def law(self, y: float, accepted: bool) -> float:
        """u(k): the first planned input (N·m); x̂(k) does not depend on y(k)."""
        return self._plan()

    def linear_realisation(self) -> Realisation:
        """The explicit law with the observer (no QP, gate or saturation): :func:`cwstab.design.loop.mpc_realisation`.

        The constrained MPC runs this law while no bound is active.
        """
        return mpc_realisation(self.design)
