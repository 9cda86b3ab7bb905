"""The PID for N rows at once (the batched engine's form of :class:`cwstab.controllers.pid.law.PID`)."""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import PIDSettings
from cwstab.controllers.batch_gate import BatchGate, GateCounters
from cwstab.safety import GateParams
from cwstab.validate import BoolArray, FloatArray


class BatchPID(GateCounters):
    """:class:`cwstab.controllers.pid.law.PID` for N rows (same gains, one state per row).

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
