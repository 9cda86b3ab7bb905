"""The estimation-based MPC for N rows at once (the batched engine's form of
:class:`cwstab.controllers.mpc.law.EstimationMPC`)."""

from __future__ import annotations

import numpy as np

from cwstab.controllers.batch_gate import BatchGate, GateCounters
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import DesignError
from cwstab.estimators.observer import ObserverNumbers
from cwstab.validate import BoolArray, FloatArray


class BatchMPC(GateCounters, ObserverNumbers):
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
        if design.sensing is not None:
            raise DesignError(
                "observer.sensors: the batched engine runs the angle observer only; the IMU estimator "
                "('all') runs in the per-run simulator (cwstab compare)"
            )
        self.design = design
        self.n = n
        self.name = "mpc_constrained" if constrained else "mpc_unconstrained"
        self._take_observer(design.estimator)
        self._Phi = design.mpc.Phi
        self._gamma = design.mpc.gamma
        self._gamma_rate = design.mpc.gamma_rate  # ramp wind model (4 observer states); None: constant
        self._gain_rate = design.mpc.gain_rate
        self._k = design.mpc.k_first
        self._gain_z = design.mpc.gain_z
        self._gain_w = design.mpc.gain_w
        self.constrained = constrained
        self._qp = None
        if constrained:
            from cwstab.controllers.mpc.qp_daqp import DaqpQP

            self._qp = DaqpQP(design.qp)
        self.gate = BatchGate(design.gate, n)
        self.reset()

    def reset(self) -> None:
        """Zero estimates, empty command buffers, zero counters."""
        n = self.n
        self._xh = np.zeros((self._na, n))
        self._buf = np.zeros((max(self._nb, 1), n))
        self._tf = np.zeros(n)
        self.qp_fallbacks = np.zeros(n, dtype=np.int64)
        self.qp_solves = 0
        self.gate.reset()

    @property
    def tau_w_hat(self) -> FloatArray:
        """The (filtered) wind-torque estimates fed forward at the last step, N·m."""
        return self._tf

    def _free_response(self) -> FloatArray:
        """F (Np, N), element-wise in the order of ``Φ z + γ τf (+ γ_r ṙ̂)``."""
        Phi = self._Phi
        z = [self._xh[0], self._xh[1], *(self._buf[i] for i in range(self._nb))]
        F = Phi[:, 0, None] * z[0]
        for j in range(1, len(z)):
            F = F + Phi[:, j, None] * z[j]
        F = F + self._gamma[:, None] * self._tf
        if self._gamma_rate is not None:  # ramp wind model: the predicted rest of the wind
            F = F + self._gamma_rate[:, None] * self._xh[3]
        return np.asarray(F, dtype=float)

    def _explicit(self, F: FloatArray) -> FloatArray:
        k = self._k
        u = k[0] * F[0]
        for j in range(1, k.size):
            u = u + k[j] * F[j]
        return np.asarray(u, dtype=float)

    def step(self, y: FloatArray) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,))."""
        xh = self._xh
        acc = self.gate.accept(y, xh[0])
        self._tf = self._tf + self._alpha * (xh[2] - self._tf)
        tau = self.gate.guard(self._law(y, acc) - self._tf)
        buf, kd, A, B0, B1, L = self._buf, self._kd, self._Aa, self._B0, self._B1, self._L
        t0 = tau if kd == 0 else buf[kd - 1]
        all_acc = bool(acc.all())
        innov = y - xh[0] if all_acc else np.where(acc, y - xh[0], 0.0)
        xn = []
        for i in range(self._na):
            v = A[i, 0] * xh[0]
            for j in range(1, self._na):
                v = v + A[i, j] * xh[j]
            v = v + B0[i] * t0
            v = v + L[i] * innov if all_acc else np.where(acc, v + L[i] * innov, v)
            if self._nb > kd:
                v = v + B1[i] * buf[kd]
            xn.append(v)
        new = np.stack(xn)
        bad = ~np.all(np.isfinite(new), axis=0)
        if np.any(bad):
            new[:, bad] = 0.0
            self._tf = np.where(bad, 0.0, self._tf)
        self._xh = new
        if self._nb:
            buf[1:] = buf[:-1].copy()
            buf[0] = tau
        return tau

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        """The command before feed-forward and guard, N·m (the MPC plan's first move)."""
        if self.constrained:
            F = self._free_response()
            return self._constrained(F, self._explicit(F))
        # u = k·(Φ z + γ τf [+ γ_r ṙ̂]) in its state-feedback form (the same law, summed in another order)
        xh, gz = self._xh, self._gain_z
        u = gz[0] * xh[0] + gz[1] * xh[1]
        for j in range(self._nb):
            u = u + gz[2 + j] * self._buf[j]
        u = u + self._gain_w * self._tf
        if self._gamma_rate is not None:
            u = u + self._gain_rate * xh[3]
        return np.asarray(u, dtype=float)

    def _constrained(self, F: FloatArray, u: FloatArray) -> FloatArray:
        """Explicit law where no bound is active, DAQP elsewhere; fallbacks counted per row."""
        qp = self.design.qp
        tf = self._tf
        finite = np.all(np.isfinite(F), axis=0) & np.isfinite(tf)
        self.qp_fallbacks += ~finite
        # the unconstrained plan's free moves (one per block of U = T w; every move without blocking)
        Kf = self.design.mpc.K_full[np.argmax(self.design.mpc.blocking, axis=0)]
        v = np.zeros((Kf.shape[0], F.shape[1]))
        for j in range(Kf.shape[1]):
            v = v + Kf[:, j, None] * np.where(finite, F[j], 0.0)
        v = v / qp.tau_max
        lb = -1.0 + tf / qp.tau_max
        ub = 1.0 + tf / qp.tau_max
        yn = np.zeros((qp.n_c, F.shape[1]))  # the constrained outputs
        for j in range(qp.n_v):
            yn = yn + qp.Gn[:, j, None] * v[j]
        yn = yn + np.where(finite, F[: qp.n_c], 0.0) / qp.theta_max
        margin = 1e-9
        inside = (
            np.all(v >= lb + margin, axis=0)
            & np.all(v <= ub - margin, axis=0)
            & np.all(np.abs(yn) <= 1.0 - margin, axis=0)
        )
        need = np.flatnonzero(finite & ~inside)
        if need.size == 0:
            return u
        assert self._qp is not None
        u = u.copy()
        for i in need.tolist():
            self.qp_solves += 1
            try:
                U = self._qp.solve(F[:, i], float(tf[i]))
            except Exception:  # a solver failure is a counted fallback, never a crash
                U = None
            if U is None or not np.all(np.isfinite(U)):
                self.qp_fallbacks[i] += 1
            else:
                u[i] = float(U[0])
        return u
