"""The shared machinery of the batched laws: the sensor gate for N rows and its counters.

Each family's batched law (``controllers/<family>/batch.py``) is its scalar law with one state per row,
element-wise in the scalar code's order, so its commands equal the scalar ones to rounding
(tests/test_batch.py); :mod:`cwstab.simulate.batch` runs them.
"""

from __future__ import annotations

import math

import numpy as np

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


class GateCounters:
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
