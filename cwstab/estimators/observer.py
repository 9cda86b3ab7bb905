"""The predictor-form wind-torque observer on x_a = (θ, θ', τw) (ramp model: (θ, θ', τw, ṙ)) with its sensor gate.

Per sample k (see :mod:`cwstab.estimators.base` for the order a controller calls it in):

* :meth:`DisturbanceObserver.observe`: the sensor gate decides whether y(k) may be used (prediction
  θ̂(k)); the fed-forward estimate is low-passed, ``τf ← τf + α (τ̂w − τf)``;
* :meth:`DisturbanceObserver.update`: ``x̂(k+1) = A_a x̂ + B0_a τm(k−kd) + B1_a τm(k−kd−1) + L (y(k) − θ̂)``,
  the last term only when y(k) was accepted (a rejected reading: predict without the measurement
  update); the command history shifts in τm(k).
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.estimators.design import EstimatorDesign
from cwstab.realisation import Realisation, command
from cwstab.safety import SensorGate, as_reading
from cwstab.validate import FloatArray


class ObserverNumbers:
    """The numbers an observer's update runs on, taken from its design (this observer's and the batched engine's).

    ``Ts`` (s), the command-buffer length and delay in samples, ``A_a``, ``B0_a``, ``B1_a``, the gain ``L``, the
    number of observer states and the wind filter's α.
    """

    def _take_observer(self, design: EstimatorDesign) -> None:
        self.Ts = design.Ts
        dm = design.dm
        self._nb = dm.n_buffer
        self._kd = dm.kd
        self._Aa = design.aug.A
        self._B0 = design.aug.B0
        self._B1 = design.aug.B1
        self._L = design.observer.L
        self._na = design.aug.n
        self._alpha = design.wind_alpha


class DisturbanceObserver(ObserverNumbers):
    """Wind-torque observer (pole placement or Kalman gain) implementing :class:`cwstab.estimators.base.Estimator`.

    Parameters
    ----------
    design : EstimatorDesign
        Discrete model, gain, wind filter and gate numbers.
    """

    def __init__(self, design: EstimatorDesign) -> None:
        self.design = design
        self._take_observer(design)
        self.gate = SensorGate(design.gate)
        self.reset()

    def reset(self) -> None:
        """Zero estimate, empty command history, gate cleared."""
        self._xh = np.zeros(self._na)
        self._buf = np.zeros(self._nb)  # τm(k−1), τm(k−2), …
        self._tf = 0.0
        self._y = math.nan
        self._accepted = False
        self.gate.reset()

    @property
    def x_hat(self) -> FloatArray:
        """x̂(k) = (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s]) (no copy)."""
        return self._xh

    @property
    def tau_w_hat(self) -> float:
        """The (filtered) wind-torque estimate fed forward at this sample, N·m."""
        return self._tf

    @property
    def commands(self) -> FloatArray:
        """τm(k−1), τm(k−2), … (N·m; no copy)."""
        return self._buf

    def observe(self, y: float) -> bool:
        """Gate reading ``y`` (rad) against θ̂(k) and advance the wind filter; True if accepted."""
        y = as_reading(y)
        self._y = y
        self._accepted = accepted = self.gate.accept(y, float(self._xh[0]))
        self._tf += self._alpha * (self._xh[2] - self._tf)
        return accepted

    def guard(self, tau: float) -> float:
        """The gate's command guard (finite, within ±τmax, ramped to zero in a declared failure), N·m."""
        return self.gate.guard(tau)

    def update(self, tau: float) -> None:
        """x̂(k+1) with the guarded command ``tau`` (N·m) of this sample; shift the command history."""
        xh, buf, kd = self._xh, self._buf, self._kd
        t0 = tau if kd == 0 else buf[kd - 1]
        xn = self._Aa @ xh + self._B0 * t0
        if self._accepted:
            xn += self._L * (self._y - xh[0])
        if self._nb > kd:  # fractional delay: the older command still acts early in the interval
            xn += self._B1 * buf[kd]
        if not all(math.isfinite(v) for v in xn):
            # cannot happen with finite gains and guarded inputs; if it ever does, start over
            # from rest rather than let a NaN latch (the command was already guarded)
            xn = np.zeros(self._na)
            self._tf = 0.0
        self._xh = xn
        if self._nb:
            buf[1:] = buf[:-1]
            buf[0] = tau

    def linear_realisation(self) -> Realisation:
        """This observer's linear part (no gate; every reading accepted): see :func:`observer_realisation`."""
        return observer_realisation(self.design)


def observer_realisation(design: EstimatorDesign) -> Realisation:
    """The observer and its wind filter as a realisation (python-control's conventions, :mod:`cwstab.realisation`).

    States ``x_hat[0..na-1]`` (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s]) and ``tau_f`` (the filtered estimate of the last
    sample, N·m); inputs ``theta`` (the reading, rad) and the commands it uses (N·m): ``tau_m`` (this sample's, when
    the delay is 0 samples) or ``tau_m[k-kd]``, and ``tau_m[k-kd-1]`` with a fractional delay; outputs ``x_hat[i]``
    (x̂(k)) and ``tau_f`` (this sample's fed-forward estimate ``(1 − α) τf + α τ̂w``)::

        x̂⁺ = (A_a − L C_a) x̂ + L θ + B0_a τm(k−kd) + B1_a τm(k−kd−1),   τf⁺ = (1 − α) τf + α τ̂w
    """

    na, nb, kd = design.aug.n, design.dm.n_buffer, design.dm.kd
    aug, L, alpha = design.aug, design.observer.L, design.wind_alpha
    xs = tuple(f"x_hat[{i}]" for i in range(na))
    uses = [kd] + ([kd + 1] if nb > kd else [])
    inputs = ("theta", *(command(j) for j in uses))
    A = np.zeros((na + 1, na + 1))
    A[:na, :na] = aug.A - np.outer(L, aug.C[0])
    a_f = np.zeros(na + 1)
    a_f[na] = 1.0 - alpha
    a_f[2] = alpha
    A[na] = a_f
    B = np.zeros((na + 1, len(inputs)))
    B[:na, 0] = L
    B[:na, 1] = aug.B0
    if nb > kd:
        B[:na, 2] = aug.B1
    C = np.vstack([np.eye(na, na + 1), a_f])
    return Realisation(A, B, C, np.zeros((na + 1, len(inputs))), inputs, (*xs, "tau_f"), (*xs, "tau_f"), design.Ts)
