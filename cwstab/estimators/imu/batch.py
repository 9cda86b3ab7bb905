"""The IMU estimator for N rows at once: the one implementation (a single run is N = 1, :mod:`.observer`).

Per control sample, as :mod:`cwstab.estimators.imu.observer` describes: :meth:`BatchImuObserver.sense` takes the
rows' IMU samples of ``(t_{k−1}, t_k]`` (``(ratio, channels, N)``), :meth:`~BatchImuObserver.observe` advances every
row's fast predictor over the last period (each fast sample with the gain of the channels its row's gates
accepted and, with two IMUs, whose IMU is not isolated: :mod:`cwstab.estimators.imu.isolation`) to ``x̂(t_k)``,
gates the samples at ``t_k`` and advances the wind filter; :meth:`~BatchImuObserver.guard`
is the command guard; :meth:`~BatchImuObserver.update` stores the guarded commands. Rows whose accepted channel
sets differ take different gains: the rows are grouped by their set (at most 2^channels groups).

The per-step arithmetic is numpy on ``(states, N)`` arrays whatever N is: at N = 1 it costs what the scalar
form's matrix products did (the fast steps are matrix–vector products either way), so there is no separate
scalar law to keep in step.
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.estimators.imu.isolation import BatchIsolation
from cwstab.safety import BatchGate
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchGateSet:
    """The channels' gates and the command guard of N rows (the :class:`~cwstab.safety.BatchGate`
    interface the batched controllers read: ``rejected``, ``failures``, ``failed``, ``guard``, ``reset``)."""

    def __init__(self, design: ImuEstimatorDesign, n: int) -> None:
        self.n = n
        self.channels = [BatchGate(g, n) for g in design.gates]
        self.angle_channels = [i for i, c in enumerate(design.channels) if c.kind == "angle"]
        self._guard = BatchGate(design.gate, n)
        self.isolation = None if design.isolation is None else BatchIsolation(design.isolation, n)
        """The cross-IMU check of two IMUs (:mod:`cwstab.estimators.imu.isolation`), else None."""
        self.reset()

    def reset(self) -> None:
        """Clear every gate (and the isolation)."""
        for g in self.channels:
            g.reset()
        self._guard.reset()
        if self.isolation is not None:
            self.isolation.reset()
        self.failures = np.zeros(self.n, dtype=np.int64)

    @property
    def rejected(self) -> IntArray:
        """Samples rejected per row since reset, every channel."""
        total = np.zeros(self.n, dtype=np.int64)
        for g in self.channels:
            total = total + g.rejected
        return total

    @property
    def failed(self) -> BoolArray:
        """Rows in a declared failure of the set (every angle channel failed)."""
        return self._guard.failed

    def settle(self) -> None:
        """Declare or clear each row's failure from its channels' (once per control sample): every angle channel
        failed, or isolated (its IMU; :mod:`cwstab.estimators.imu.isolation`)."""
        iso = self.isolation
        lost = [
            self.channels[i].failed if iso is None else self.channels[i].failed | ~iso.admitted(i)
            for i in self.angle_channels
        ]
        failed = np.asarray(np.logical_and.reduce(lost), dtype=bool)
        self.failures += failed & ~self._guard.failed
        self._guard.failed = failed

    def guard(self, tau: FloatArray) -> FloatArray:
        """The commands that may leave the controllers (finite, ramped in a failure, within ±τmax), N·m."""
        return self._guard.guard(tau)


class BatchImuObserver:
    """The IMU estimator for ``n`` rows (one design, one state per row).

    Parameters
    ----------
    design : ImuEstimatorDesign
        The fast model, the gains and the gates.
    n : int
        Rows.
    """

    def __init__(self, design: ImuEstimatorDesign, n: int) -> None:
        self.design = design
        self.n = n
        self.Ts = design.Ts
        self.channels = design.channel_names
        d = design.dm_fast
        self._A, self._B0, self._B1 = design.aug.A, design.aug.B0[:, None], design.aug.B1[:, None]
        self._C = design.aug.C
        self._kd, self._frac = d.kd, d.n_buffer > d.kd
        self._r = design.ratio
        self._m = len(design.channels)
        self._na = design.aug.n
        self._nb = design.dm.n_buffer
        self._alpha = design.wind_alpha
        # each subset's gain, by the bit mask of its accepted channels (bit c: channel c)
        self._gains = {sum(1 << c for c in sub): (list(sub), L) for sub, L in design.gains.items()}
        gyros = sorted({c.imu for c in design.channels if c.kind == "rate"})
        self._bias_of = [
            (i, design.n_wind + gyros.index(c.imu)) for i, c in enumerate(design.channels) if c.kind == "rate"
        ]
        self._nh = (self._kd + 1) // self._r + 2  # control-rate commands the fast inputs reach back to
        self.gate = BatchGateSet(design, n)
        self.reset()

    def reset(self) -> None:
        """Zero estimates, empty command histories, gates cleared."""
        n = self.n
        self.xh = np.zeros((self._na, n))
        self.buf = np.zeros((self._nb, n))
        self._hist = np.zeros((self._nh, n))  # τm(k−1), τm(k−2), … per row
        self.tf = np.zeros(n)
        self._k = 0
        self._held = np.full((self._m, n), math.nan)
        self._held_ok = np.zeros((self._m, n), dtype=bool)
        self._use = np.zeros((self._m, n), dtype=bool)  # accepted and its IMU not isolated
        self._block = np.full((self._r, self._m, n), math.nan)
        self.gate.reset()

    def sense(self, block: FloatArray) -> None:
        """The rows' IMU samples of the last control period, ``(ratio, channels, N)`` (rad, rad/s)."""
        b = np.asarray(block, dtype=float)
        if b.shape != (self._r, self._m, self.n):
            b = np.full((self._r, self._m, self.n), math.nan)  # a malformed block is a lost one, never a crash
        self._block = b

    def _u(self, i: int, k0: int) -> FloatArray:
        """τm at fast index ``i`` per row (the command of control sample ⌊i/r⌋; 0 before the first)."""
        c = i // self._r if i >= 0 else -1
        if c < 0:
            return np.zeros(self.n)
        return np.asarray(self._hist[k0 - c], dtype=float)

    def _gate_row(self, y: FloatArray) -> None:
        pred = self._C @ self.xh
        for c, g in enumerate(self.gate.channels):
            self._held_ok[c] = g.accept(y[c], pred[c])
        self._held = y.copy()
        iso = self.gate.isolation
        if iso is None:
            self._use = self._held_ok
            return
        with np.errstate(invalid="ignore"):  # a signalling-NaN reading (garbage) is rejected above, not warned on
            innov = y - pred
        iso.step(innov, self._held_ok, [g.run for g in self.gate.channels])
        self._use = iso.usable(self._held_ok)

    def _advance(self, j: int, k0: int) -> None:
        """x̂(j) → x̂(j+1) for every row with its held sample j (the channels it accepted)."""
        xh = self.xh
        xn = self._A @ xh + self._B0 * self._u(j - self._kd, k0)
        masks = np.zeros(self.n, dtype=np.int64)
        for c in range(self._m):
            masks |= self._use[c].astype(np.int64) << c
        for mask in np.unique(masks).tolist():
            got = self._gains.get(mask)
            if got is None:  # no channel, or a set without a stabilising gain: predict only
                continue
            idx, L = got
            rows = masks == mask
            if rows.all():
                xn += L @ (self._held[idx] - self._C[idx] @ xh)
            else:
                xn[:, rows] += L @ (self._held[idx][:, rows] - self._C[idx] @ xh[:, rows])
        if self._frac:
            xn += self._B1 * self._u(j - self._kd - 1, k0)
        bad = ~np.all(np.isfinite(xn), axis=0)
        if bad.any():  # cannot happen with finite gains and guarded inputs: such a row starts over from rest
            xn[:, bad] = 0.0
            self.tf = np.where(bad, 0.0, self.tf)
        self.xh = xn

    def observe(self) -> BoolArray:
        """Advance to x̂(t_k) over the last period's samples, gate t_k's; per row: an angle sample accepted."""
        r, k = self._r, self._k
        block = self._block
        if k > 0:
            j0 = (k - 1) * r
            for i in range(r):
                self._advance(j0 + i, k - 1)
                if i < r - 1:
                    self._gate_row(block[i])
        self._gate_row(block[r - 1])
        if k == 0:  # the wing starts at rest: a gyro's first accepted sample is its bias
            for c, b in self._bias_of:
                self.xh[b] = np.where(self._held_ok[c], self._held[c] - self.xh[1], self.xh[b])
        self.gate.settle()
        self.tf = self.tf + self._alpha * (self.xh[2] - self.tf)
        self._block = np.full((r, self._m, self.n), math.nan)  # a period without sense() is a lost one
        return np.asarray(np.logical_or.reduce([self._use[i] for i in self.gate.angle_channels]), dtype=bool)

    def guard(self, tau: FloatArray) -> FloatArray:
        """The set's command guard, N·m per row."""
        return self.gate.guard(tau)

    def update(self, tau: FloatArray) -> None:
        """Store the guarded commands (N·m per row) of this sample; shift the command histories."""
        if self._nb:
            self.buf[1:] = self.buf[:-1].copy()
            self.buf[0] = tau
        self._hist[1:] = self._hist[:-1].copy()
        self._hist[0] = tau
        self._k += 1
