"""The controllers of the batched engine: the sensor gate, the PID, the estimation MPC and the PID + feed-forward
for N rows at once (:mod:`cwstab.simulate.batch` re-exports them; see its docstring for the rules they follow).

Each is the scalar controller of :mod:`cwstab.controllers` (and :mod:`cwstab.safety`) with one state per row,
element-wise in the scalar code's order, so its commands equal the scalar ones to rounding (tests/test_batch.py).
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import PIDSettings, Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc, gate_params
from cwstab.errors import ConfigError
from cwstab.estimators.observer import ObserverNumbers
from cwstab.model import RollModel
from cwstab.safety import GateParams
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchGate:
    """:class:`cwstab.safety.SensorGate` for N rows: the same rules, in the same order (docs/safety.md)."""

    def __init__(self, params: GateParams, n: int) -> None:
        self.params = params
        self.n = n
        self.reset()

    def reset(self) -> None:
        """Clear the counters and the history."""
        n = self.n
        self.rejected = np.zeros(n, dtype=np.int64)
        self.failures = np.zeros(n, dtype=np.int64)
        self.failed = np.zeros(n, dtype=bool)
        self.run = np.zeros(n, dtype=np.int64)
        self._same = np.zeros(n, dtype=np.int64)
        self._last_y = np.full(n, math.nan)
        self._last_tau = np.zeros(n)

    def accept(self, y: FloatArray, y_pred: FloatArray) -> BoolArray:
        """Which readings may be used (rad; predicted readings rad); updates the counters."""
        p = self.params
        ok = np.isfinite(y) & (np.abs(y) < p.theta_bound)
        if p.stale > 0:
            same = np.where(y == self._last_y, self._same + 1, 0)
            self._same = np.where(ok, same, self._same)
            self._last_y = np.where(ok, y, self._last_y)
            ok &= self._same < p.stale
        if p.gate > 0.0:
            r = y - y_pred
            ok &= ~((self.run < p.reacquire) & np.isfinite(r) & (np.abs(r) > p.gate))
            if p.stale > 0:  # the gate re-opens only for a fresh reading
                ok &= ~((self.run >= p.reacquire) & (self._same > 0))
        rej = ~ok
        self.run = np.where(ok, 0, self.run + 1)
        self.rejected += rej
        self.failed &= rej
        newly = rej & ~self.failed & (self.run >= p.fail_samples)
        self.failed |= newly
        self.failures += newly
        return ok

    def guard(self, tau: FloatArray) -> FloatArray:
        """The commands that may leave the controllers (N·m): finite, ramped in a failure, within ±τmax."""
        p = self.params
        last = self._last_tau
        if not np.isfinite(tau).all():
            tau = np.where(np.isfinite(tau), tau, last)
        if self.failed.any():
            ramp = np.where(last > 0.0, np.maximum(last - p.ramp_step, 0.0), np.minimum(last + p.ramp_step, 0.0))
            tau = np.where(self.failed, ramp, tau)
        tau = np.minimum(np.maximum(tau, -p.tau_max), p.tau_max)
        self._last_tau = tau
        return np.asarray(tau, dtype=float)


class _GateCounters:
    """The counters of a batched controller's sensor gate, per row."""

    gate: BatchGate

    @property
    def rejected(self) -> IntArray:
        """Readings rejected per row since reset."""
        return self.gate.rejected

    @property
    def failures(self) -> IntArray:
        """Declared sensor failures per row since reset."""
        return self.gate.failures


class BatchPID(_GateCounters):
    """:class:`cwstab.controllers.pid.PID` for N rows (same gains, one state per row).

    As the scalar PID, the first accepted reading after g samples bridges the gap (filter
    ``1 − (1 − α)^g``, integral ``+ gi·Ts·e`` with gi the samples up to a declared failure,
    Euler difference over ``g·Ts``) — except when the accept decision comes from outside
    (``pid_ff``), where the scalar PID never sees the rejected samples either.
    """

    name = "pid"

    def __init__(self, settings: PIDSettings, tau_max: float, gate: GateParams, n: int) -> None:
        self.settings = settings
        self.Ts = settings.Ts
        self.tau_max = float(tau_max)
        self.n = n
        tf = settings.filter_tau_s
        self._alpha = self.Ts / (tf + self.Ts) if tf > 0 else 1.0
        self._i_max = self.tau_max / settings.Ki if settings.Ki > 0 else np.inf
        self.gate = BatchGate(gate, n)
        self.reset()

    def reset(self) -> None:
        """Zero filter, integral and derivative history."""
        n = self.n
        self._started = np.zeros(n, dtype=bool)
        self._theta_f = np.zeros(n)
        self._integral = np.zeros(n)
        self._e_prev = np.zeros(n)
        self._has_prev = np.zeros(n, dtype=bool)
        self._d = np.zeros((3, n))  # derivative history, oldest first (unfilled slots 0)
        self._count = np.zeros(n, dtype=np.int64)
        self._co = np.zeros(n)
        self._gap = np.ones(n)  # samples since the last accepted reading (own gate only)
        self._igap = np.ones(n)  # of those, the samples before a declared failure (the integral's bridge)
        self._gapped = False
        self._steady = False
        self.gate.reset()
        self.qp_fallbacks = np.zeros(n, dtype=np.int64)
        self.qp_solves = 0

    @property
    def tau_w_hat(self) -> FloatArray:
        """No wind estimate: NaN."""
        return np.full(self.n, math.nan)

    def step(self, y: FloatArray, accept: BoolArray | None = None) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,)).

        ``accept`` replaces this PID's own gate decision (``pid_ff``: the estimator's gate decides).
        """
        s = self.settings
        if self._steady:  # every row past its first three accepted readings: no first-sample branches
            acc = self.gate.accept(y, self._theta_f) if accept is None else accept
            if acc.all() and not self._gapped:
                tf_new = self._theta_f + self._alpha * (y - self._theta_f)
                e = -tf_new
                integ = np.minimum(np.maximum(self._integral + self.Ts * e, -self._i_max), self._i_max)
                de = (e - self._e_prev) / self.Ts
                d = self._d
                d[0], d[1], d[2] = d[1], d[2], de
                d_avg = (((0.0 + d[0]) + d[1]) + d[2]) / 3
                co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
                self._theta_f, self._integral, self._e_prev = tf_new, integ, e
                out = self.gate.guard(co)
                self._co = out
                return out
        else:
            acc = self.gate.accept(y, np.where(self._started, self._theta_f, y)) if accept is None else accept
        g = self._gap
        alpha = np.where(g == 1.0, self._alpha, 1.0 - (1.0 - self._alpha) ** g) if self._gapped else self._alpha
        tf_new = np.where(self._started, self._theta_f + alpha * (y - self._theta_f), y)
        e = -tf_new
        gts = g * self.Ts if self._gapped else self.Ts
        igts = self._igap * self.Ts if self._gapped else self.Ts
        integ = np.minimum(np.maximum(self._integral + igts * e, -self._i_max), self._i_max)
        de = np.where(self._has_prev, (e - self._e_prev) / gts, 0.0)
        c = self._count
        d0, d1, d2 = self._d
        full = c >= 3
        n0 = np.where(full, d1, np.where(c == 0, de, d0))
        n1 = np.where(full, d2, np.where(c == 1, de, d1))
        n2 = np.where(full, de, np.where(c == 2, de, d2))
        cnt = np.minimum(c + 1, 3)
        d_avg = (((0.0 + n0) + n1) + n2) / cnt
        co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
        self._theta_f = np.where(acc, tf_new, self._theta_f)
        self._started |= acc
        self._integral = np.where(acc, integ, self._integral)
        self._e_prev = np.where(acc, e, self._e_prev)
        self._has_prev |= acc
        self._d = np.where(acc[None, :], np.stack([n0, n1, n2]), self._d)
        self._count = np.where(acc, cnt, c)
        if accept is None:
            self._gap = np.where(acc, 1.0, g + 1.0)
            self._igap = np.where(acc, 1.0, np.where(self.gate.failed, self._igap, self._igap + 1.0))
            self._gapped = bool(np.any(self._gap > 1.0))
        self._steady = bool(np.all(self._count >= 3) and self._has_prev.all() and self._started.all())
        out = self.gate.guard(np.where(acc, co, self._co))
        self._co = np.where(acc, out, self._co)
        return out


class BatchMPC(_GateCounters, ObserverNumbers):
    """:class:`cwstab.controllers.mpc.EstimationMPC` for N rows (one design, one observer state per row).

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
            from cwstab.controllers.qp_daqp import DaqpQP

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


class BatchPIDFF(BatchMPC):
    """:class:`cwstab.controllers.pid_ff.PIDFeedForward` for N rows: the PID law, the MPC design's observer.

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


BatchController = BatchPID | BatchMPC
BATCH_CONTROLLERS = ("pid", "mpc_unconstrained", "mpc_constrained", "pid_ff")
"""The controllers the batched engine runs."""


def make_batch_controller(
    name: str,
    model: RollModel,
    settings: Settings,
    n: int,
    design: EstimationMPCDesign | None = None,
) -> BatchController:
    """The batched controller ``name`` designed on ``model`` with ``settings`` for ``n`` rows."""
    if name == "pid":
        return BatchPID(settings.pid, settings.wing.tau_max_Nm, gate_params(settings, settings.pid.Ts), n)
    if name not in BATCH_CONTROLLERS:
        raise ConfigError(f"controller {name!r}: unknown (expected one of {', '.join(BATCH_CONTROLLERS)})")
    design = design or design_estimation_mpc(model, settings)
    if name == "pid_ff":
        if not math.isclose(settings.pid.Ts, settings.mpc.Ts, rel_tol=0.0, abs_tol=1e-12):
            raise ConfigError("pid_ff: the batched engine needs pid.Ts = mpc.Ts (it runs the MPC design's observer)")
        return BatchPIDFF(design, settings.pid, n)
    return BatchMPC(design, n, constrained=name == "mpc_constrained")
