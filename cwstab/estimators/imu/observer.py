"""The IMU estimator at run time: a steady-state Kalman predictor at the IMU rate on every configured channel.

Once per control sample k the controller hands it the block of IMU samples of ``(t_{k−1}, t_k]``
(:meth:`ImuObserver.sense`: ``r`` rows, one column per channel, the last row at ``t_k``) and then, in the
order of :mod:`cwstab.estimators.base`:

* :meth:`ImuObserver.observe` advances the fast predictor over the last control period — fast sample by fast
  sample, with the measurement update of the channels whose gate accepted that sample (the gain of that
  channel subset: :attr:`~cwstab.estimators.imu.design.ImuEstimatorDesign.gains`) — to ``x̂(t_k)`` from the
  samples up to ``t_k − Ts/r``; it then gates the block's last row (``t_k``) and keeps it for the next period,
  and advances the fed-forward wind filter;
* :meth:`ImuObserver.update` stores the guarded command (it acts on the next period's fast samples).

With one angle channel at the control rate this is :class:`cwstab.estimators.observer.DisturbanceObserver`,
number for number: the update ``x̂(k) → x̂(k+1)`` with y(k) only moves from the end of step k to the start of
step k+1.

Each channel has its own :class:`~cwstab.safety.SensorGate` (at the IMU rate); the command guard declares a
failure when every angle channel's gate has declared one (a gyro alone cannot hold the angle), and then ramps
the command to zero as today.
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.safety import SensorGate
from cwstab.validate import FloatArray


class GateSet:
    """The channels' gates and the one command guard (the :class:`~cwstab.safety.SensorGate` interface).

    ``rejected`` counts rejected samples over every channel; ``failures`` the declared failures of the set.
    """

    def __init__(self, design: ImuEstimatorDesign) -> None:
        self.channels = [SensorGate(g) for g in design.gates]
        self.angle_channels = [i for i, c in enumerate(design.channels) if c.kind == "angle"]
        self._guard = SensorGate(design.gate)
        self.reset()

    def reset(self) -> None:
        """Clear every gate."""
        for g in self.channels:
            g.reset()
        self._guard.reset()
        self.failures = 0

    @property
    def rejected(self) -> int:
        """Samples rejected since reset, every channel."""
        return sum(g.rejected for g in self.channels)

    @property
    def failed(self) -> bool:
        """A failure of the set is declared now (every angle channel has failed)."""
        return self._guard.failed

    def settle(self) -> None:
        """Declare or clear the set's failure from the channels' (once per control sample)."""
        failed = all(self.channels[i].failed for i in self.angle_channels)
        if failed and not self._guard.failed:
            self.failures += 1
        self._guard.failed = failed

    def guard(self, tau: float) -> float:
        """The command that may leave the controller (finite, within ±τmax, ramped to zero in a failure), N·m."""
        return self._guard.guard(tau)


class ImuObserver:
    """The IMU estimator (an :class:`cwstab.estimators.base.Estimator` that also takes :meth:`sense`).

    Parameters
    ----------
    design : ImuEstimatorDesign
        The fast model, the gains and the gates.
    """

    def __init__(self, design: ImuEstimatorDesign) -> None:
        self.design = design
        self.Ts = design.Ts
        self.channels = design.channel_names
        d = design.dm_fast
        self._A, self._B0, self._B1 = design.aug.A, design.aug.B0, design.aug.B1
        self._C = design.aug.C
        self._kd, self._frac = d.kd, d.n_buffer > d.kd
        self._r = design.ratio
        self._m = len(design.channels)
        self._na = design.aug.n
        self._nb = design.dm.n_buffer
        self._gains = design.gains
        self._alpha = design.wind_alpha
        gyros = sorted({c.imu for c in design.channels if c.kind == "rate"})
        self._bias_of = [
            (i, design.n_wind + gyros.index(c.imu)) for i, c in enumerate(design.channels) if c.kind == "rate"
        ]
        # control-rate commands the fast inputs reach back to: u_f(j − kd_f − 1) at the period's first sample
        self._nh = (self._kd + 1) // self._r + 2
        self.gate = GateSet(design)
        self.reset()

    def reset(self) -> None:
        """Zero estimate, empty command history, gates cleared."""
        self._xh = np.zeros(self._na)
        self._buf = np.zeros(self._nb)
        self._hist = np.zeros(self._nh)  # τm(k−1), τm(k−2), … (the fast inputs' source)
        self._tf = 0.0
        self._k = 0
        self._held = np.full(self._m, math.nan)
        self._held_ok = np.zeros(self._m, dtype=bool)
        self._block = np.full((self._r, self._m), math.nan)
        self.gate.reset()

    @property
    def x_hat(self) -> FloatArray:
        """x̂(t_k) = (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s], gyro biases rad/s) (no copy)."""
        return self._xh

    @property
    def tau_w_hat(self) -> float:
        """The (filtered) wind-torque estimate fed forward at this sample, N·m."""
        return self._tf

    @property
    def commands(self) -> FloatArray:
        """τm(k−1), τm(k−2), … (N·m; no copy)."""
        return self._buf

    def sense(self, block: FloatArray) -> None:
        """The IMU samples of the last control period, ``(ratio, channels)`` (rad, rad/s); the last row at t_k."""
        b = np.asarray(block, dtype=float)
        if b.shape != (self._r, self._m):
            b = np.full((self._r, self._m), math.nan)  # a malformed block is a lost one, never a crash
        self._block = b

    def _u(self, i: int, k0: int) -> float:
        """τm at fast index ``i`` (the command of control sample ⌊i/r⌋; 0 before the first), ``k0`` = k − 1."""
        c = i // self._r if i >= 0 else -1
        if c < 0:
            return 0.0
        return float(self._hist[k0 - c])

    def _gate_row(self, y: FloatArray) -> None:
        xh = self._xh
        ok = self._held_ok
        for c, g in enumerate(self.gate.channels):
            v = float(y[c])
            ok[c] = g.accept(v, float(self._C[c] @ xh))
            self._held[c] = v

    def _advance(self, j: int, k0: int) -> None:
        """x̂(j) → x̂(j+1) with the held sample j (its accepted channels) and the commands that act at j."""
        xh = self._xh
        xn = self._A @ xh + self._B0 * self._u(j - self._kd, k0)
        sub = tuple(int(c) for c in np.flatnonzero(self._held_ok))
        L = self._gains.get(sub) if sub else None
        if L is not None:
            idx = list(sub)
            xn += L @ (self._held[idx] - self._C[idx] @ xh)
        if self._frac:
            xn += self._B1 * self._u(j - self._kd - 1, k0)
        if not all(math.isfinite(v) for v in xn):
            xn = np.zeros(self._na)  # cannot happen with finite gains and guarded inputs: start over from rest
            self._tf = 0.0
        self._xh = xn

    def observe(self, y: float) -> bool:
        """Advance x̂ to t_k over the last period's samples and gate t_k's; True if an angle sample was accepted.

        ``y`` (the controller's angle reading) is not used: the block of :meth:`sense` holds it.
        """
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
                if self._held_ok[c]:
                    self._xh[b] = self._held[c] - self._xh[1]
        self.gate.settle()
        self._tf += self._alpha * (self._xh[2] - self._tf)
        self._block = np.full((r, self._m), math.nan)  # a period without sense() is a lost one
        return bool(any(self._held_ok[i] for i in self.gate.angle_channels))

    def guard(self, tau: float) -> float:
        """The set's command guard (finite, within ±τmax, ramped to zero in a declared failure), N·m."""
        return self.gate.guard(tau)

    def update(self, tau: float) -> None:
        """Store the guarded command ``tau`` (N·m) of this sample; shift the command histories."""
        if self._nb:
            buf = self._buf
            buf[1:] = buf[:-1]
            buf[0] = tau
        h = self._hist
        h[1:] = h[:-1]
        h[0] = tau
        self._k += 1
