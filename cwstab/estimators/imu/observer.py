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

Each channel has its own gate (at the IMU rate); the command guard declares a failure when every angle channel's
gate has declared one (a gyro alone cannot hold the angle), and then ramps the command to zero as today. With two
IMUs measuring a common channel kind, the cross-IMU check of :mod:`cwstab.estimators.imu.isolation` isolates an
inconsistent IMU (its samples take no update; the remaining subset's gain runs) and re-admits it when it agrees
again; :attr:`ImuObserver.isolation` counts both (None with one IMU).

One implementation: this single-run form is :class:`cwstab.estimators.imu.batch.BatchImuObserver` with one row
(its per-step arithmetic is matrix–vector products at N = 1 too, so a scalar copy would buy nothing).
"""

from __future__ import annotations

import numpy as np

from cwstab.estimators.imu.batch import BatchImuObserver
from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.validate import FloatArray


class GateSet:
    """The one row's gate counters (the :class:`~cwstab.safety.SensorGate` attributes a controller reads)."""

    def __init__(self, batch: BatchImuObserver) -> None:
        self._gates = batch.gate

    @property
    def rejected(self) -> int:
        """Samples rejected since reset, every channel."""
        return int(self._gates.rejected[0])

    @property
    def failures(self) -> int:
        """Declared failures of the set since reset."""
        return int(self._gates.failures[0])

    @property
    def failed(self) -> bool:
        """A failure of the set is declared now (every angle channel has failed)."""
        return bool(self._gates.failed[0])


class IsolationView:
    """The one row's cross-IMU check (:mod:`cwstab.estimators.imu.isolation`): what the closed loop records."""

    def __init__(self, batch: BatchImuObserver) -> None:
        iso = batch.gate.isolation
        assert iso is not None
        self._iso = iso

    @property
    def mask(self) -> int:
        """Bit i set while IMU i is isolated."""
        return int(self._iso.mask[0])

    @property
    def isolations(self) -> int:
        """IMU isolations since reset."""
        return int(self._iso.isolations[0])

    @property
    def recoveries(self) -> int:
        """Re-admissions of an isolated IMU since reset."""
        return int(self._iso.recoveries[0])


class ImuObserver:
    """The IMU estimator of one run (an :class:`cwstab.estimators.base.Estimator` that also takes :meth:`sense`).

    Parameters
    ----------
    design : ImuEstimatorDesign
        The fast model, the gains and the gates.
    """

    def __init__(self, design: ImuEstimatorDesign) -> None:
        self.design = design
        self.Ts = design.Ts
        self.channels = design.channel_names
        self._b = BatchImuObserver(design, 1)
        self.gate = GateSet(self._b)
        self.isolation = None if design.isolation is None else IsolationView(self._b)
        """The two-IMU check of this run (None unless two IMUs share a channel kind)."""

    def reset(self) -> None:
        """Zero estimate, empty command history, gates cleared."""
        self._b.reset()

    @property
    def x_hat(self) -> FloatArray:
        """x̂(t_k) = (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s], gyro biases rad/s) (no copy)."""
        return self._b.xh[:, 0]

    @property
    def tau_w_hat(self) -> float:
        """The (filtered) wind-torque estimate fed forward at this sample, N·m."""
        return float(self._b.tf[0])

    @property
    def commands(self) -> FloatArray:
        """τm(k−1), τm(k−2), … (N·m; no copy)."""
        return self._b.buf[:, 0]

    def sense(self, block: FloatArray) -> None:
        """The IMU samples of the last control period, ``(ratio, channels)`` (rad, rad/s); the last row at t_k."""
        b = np.asarray(block, dtype=float)
        self._b.sense(b[:, :, None] if b.ndim == 2 else b)  # a malformed block is a lost one

    def observe(self, y: float) -> bool:
        """Advance x̂ to t_k over the last period's samples and gate t_k's; True if an angle sample was accepted.

        ``y`` (the controller's angle reading) is not used: the block of :meth:`sense` holds it.
        """
        return bool(self._b.observe()[0])

    def guard(self, tau: float) -> float:
        """The set's command guard (finite, within ±τmax, ramped to zero in a declared failure), N·m."""
        return float(self._b.guard(np.array([tau], dtype=float))[0])

    def update(self, tau: float) -> None:
        """Store the guarded command ``tau`` (N·m) of this sample; shift the command histories."""
        self._b.update(np.array([tau], dtype=float))
