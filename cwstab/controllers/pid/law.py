"""The paper's baseline PID on the filtered roll angle (Section 5)."""

from __future__ import annotations

from collections import deque

import numpy as np

from cwstab.config import PIDSettings, SafetySettings
from cwstab.controllers.base import ControllerBase
from cwstab.realisation import Realisation
from cwstab.safety import GateParams, SensorGate, as_reading


class PID(ControllerBase):
    """``CO(k) = Kp e + Ki I + Kd Δe`` with ``e = −θf``.

    θf is the measured angle through a first-order low-pass (time constant ``filter_tau_s``,
    backward-Euler); ``I(k) = I(k−1) + Ts e(k)`` with ``Ki·I`` clamped to ±τmax (anti-windup);
    ``Δe`` is the mean of the last three Euler differences ``(e(k) − e(k−1))/Ts``. The output
    is saturated to ±τmax.

    Every reading first passes the sensor gate of :mod:`cwstab.safety`, with the filtered angle
    θf as the predicted reading: a rejected reading leaves filter, integral and derivative
    history untouched and the previous command is held (ramped to zero in a declared failure).
    The first accepted reading after ``g`` samples (g − 1 rejected) bridges the gap as the
    fault-free PID would on a reading held over it: the filter applies ``1 − (1 − α)^g``, the
    integral adds ``g·Ts·e`` and the Euler difference is taken over ``g·Ts`` — so a rejected
    spike does not turn into a doubled derivative kick, and the re-acquisition is short
    (docs/safety.md). Once a sensor failure is declared the PID no longer flies (the guard ramps
    the command to zero), and its integral stops: the bridge adds ``gi·Ts·e`` with gi the samples
    up to the declaration (``fail_samples``), not the whole gap — so an outage of any length
    cannot wind the integral up to its clamp (before: a 60 s outage re-acquired with 16 samples at
    −τmax and 901 samples late). Without a declared failure gi = g: fault-free runs are unchanged.

    Parameters
    ----------
    settings : PIDSettings
        Gains (N·m/rad, N·m/(rad·s), N·m·s/rad), sample time and filter.
    tau_max : float
        Actuation limit, N·m.
    gate : GateParams, optional
        The sensor gate; by default the ``[safety]`` defaults at the default IMU noise.
    """

    name = "pid"

    def __init__(self, settings: PIDSettings, tau_max: float, gate: GateParams | None = None) -> None:
        self.settings = settings
        self.Ts = settings.Ts
        self.tau_max = float(tau_max)
        tf = settings.filter_tau_s
        self._alpha = self.Ts / (tf + self.Ts) if tf > 0 else 1.0
        self._i_max = self.tau_max / settings.Ki if settings.Ki > 0 else np.inf
        if gate is None:
            gate = GateParams.from_settings(SafetySettings(), float(np.deg2rad(0.1)), self.Ts, self.tau_max)
        self.gate = SensorGate(gate)
        self.reset()

    def reset(self) -> None:
        """Zero filter, integral and derivative history."""
        self._theta_f: float | None = None
        self._integral = 0.0
        self._e_prev: float | None = None
        self._de: deque[float] = deque(maxlen=3)
        self._co = 0.0
        self._gap = 1  # samples since the last accepted reading
        self._igap = 1  # of those, the samples before a declared failure (the integral's bridge)
        self.gate.reset()

    def restart_integral(self) -> None:
        """Zero the integral (``pid_ff`` after a declared sensor failure); filter and derivative history kept."""
        self._integral = 0.0

    @property
    def rejected_samples(self) -> int:
        """Roll readings the sensor gate rejected since reset."""
        return self.gate.rejected

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since reset."""
        return self.gate.failures

    def step(self, y: float) -> float:
        """Measured θ (rad) → torque command (N·m): finite and within ±τmax whatever ``y`` is."""
        y = as_reading(y)
        pred = y if self._theta_f is None else self._theta_f
        if not self.gate.accept(y, pred):
            self._gap += 1
            if not self.gate.failed:
                self._igap += 1
            return self.gate.guard(self._co)
        s = self.settings
        g, gi = self._gap, self._igap
        self._gap = self._igap = 1
        alpha = self._alpha if g == 1 else 1.0 - (1.0 - self._alpha) ** g
        self._theta_f = y if self._theta_f is None else self._theta_f + alpha * (y - self._theta_f)
        e = -self._theta_f
        self._integral = min(max(self._integral + gi * self.Ts * e, -self._i_max), self._i_max)
        self._de.append(0.0 if self._e_prev is None else (e - self._e_prev) / (g * self.Ts))
        self._e_prev = e
        d_avg = sum(self._de) / len(self._de)
        co = s.Kp * e + s.Ki * self._integral + s.Kd * d_avg
        self._co = self.gate.guard(co)
        return self._co

    def linear_realisation(self, output: str = "tau_m") -> Realisation:
        """The linear PID (every reading accepted, integral clamp and saturation inactive) as a realisation.

        States ``theta_f`` (rad), ``integral`` (rad·s), ``e[k-1]`` (rad), ``de[k-1]``, ``de[k-2]`` (rad/s); input
        ``theta`` (rad); output ``output`` (N·m): ``θf⁺ = (1 − a) θf + a θ``, ``e = −θf⁺``, ``I⁺ = I + Ts e``,
        ``Δe = (e − e(k−1))/Ts``, ``CO = Kp e + Ki I⁺ + Kd (Δe + Δe(k−1) + Δe(k−2))/3`` (the steady state of
        :meth:`step`'s three-difference average).
        """
        s, Ts = self.settings, self.Ts
        u = np.eye(6)  # (θ, θf, I, e(k−1), Δe(k−1), Δe(k−2)) as unit rows
        theta_f = (1.0 - self._alpha) * u[1] + self._alpha * u[0]
        e = -theta_f
        integ = u[2] + Ts * e
        de = (e - u[3]) / Ts
        avg = (de + u[4] + u[5]) / 3.0
        co = s.Kp * e + s.Ki * integ + s.Kd * avg
        rows = np.array([theta_f, integ, e, de, u[4]])
        states = ("theta_f", "integral", "e[k-1]", "de[k-1]", "de[k-2]")
        return Realisation(rows[:, 1:], rows[:, :1], co[None, 1:], co[None, :1], ("theta",), (output,), states, Ts)
