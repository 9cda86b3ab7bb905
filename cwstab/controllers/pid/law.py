"""The paper's baseline PID on the filtered roll angle (Section 5): the one implementation, for one plant or N.

:class:`PIDLaw` is the law, written once element-wise over an ``ops`` namespace (:mod:`cwstab.safety`'s
:class:`~cwstab.safety.FloatOps` or :class:`~cwstab.safety.ArrayOps`); :class:`PID` is it on plain floats (a
single run, the :class:`~cwstab.controllers.base.Controller`), :class:`cwstab.controllers.pid.batch.BatchPID` on
N rows (the batched engine). The same lines run in both. The single run is not the N = 1 array form because
numpy on one-element arrays costs 15 times the float form (2.0 against 36 µs a step, ``bench/bench_law_step.py``;
docs/architecture.md), and every single-run step is timed and reported.
"""

from __future__ import annotations

import math
from typing import Any, Generic

import numpy as np

from cwstab.config import PIDSettings, SafetySettings
from cwstab.controllers.base import ControllerBase
from cwstab.realisation import Realisation
from cwstab.safety import B, C, F, FloatOps, GateLaw, GateParams, SensorGate, as_reading


class PIDLaw(Generic[F, B, C]):
    """``CO(k) = Kp e + Ki I + Kd Δe`` with ``e = −θf``, element-wise over :attr:`ops` (one plant or N rows).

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
    When the accept decision comes from outside (``pid_ff``: the estimator's gate decides), the
    rejected samples are not this law's: it holds its output and state and bridges no gap.
    """

    name = "pid"
    ops: Any
    gate: GateLaw[F, B, C]

    def _setup(self, settings: PIDSettings, tau_max: float) -> None:
        self.settings = settings
        self.Ts = settings.Ts
        self.tau_max = float(tau_max)
        tf = settings.filter_tau_s
        self._alpha = self.Ts / (tf + self.Ts) if tf > 0 else 1.0
        self._i_max = self.tau_max / settings.Ki if settings.Ki > 0 else math.inf

    def reset(self) -> None:
        """Zero filter, integral and derivative history."""
        o = self.ops
        self._started: Any = o.full(False, bool)  # a reading was accepted (θf holds one)
        self._theta_f: Any = o.full(0.0, float)
        self._integral: Any = o.full(0.0, float)
        self._e_prev: Any = o.full(0.0, float)
        self._has_prev: Any = o.full(False, bool)
        # the last three Euler differences, oldest first (unfilled slots 0), and how many are filled
        self._d0: Any = o.full(0.0, float)
        self._d1: Any = o.full(0.0, float)
        self._d2: Any = o.full(0.0, float)
        self._count: Any = o.full(0, int)
        self._co: Any = o.full(0.0, float)
        self._gap: Any = o.full(1.0, float)  # samples since the last accepted reading (own gate only)
        self._igap: Any = o.full(1.0, float)  # of those, the samples before a declared failure (the integral's bridge)
        self._gapped = False  # some row's gap exceeds one sample
        self._steady = False  # every row past its first three accepted readings
        self.gate.reset()

    def restart_integral(self) -> None:
        """Zero the integral (``pid_ff`` after a declared sensor failure); filter and derivative history kept."""
        self._integral = self.ops.full(0.0, float)

    def _law(self, y: F, accept: B | None = None) -> F:
        """Measured θ (rad) → torque command (N·m), guarded; ``accept`` replaces the own gate's decision."""
        o, s = self.ops, self.settings
        if self._steady:  # no first-sample branches
            acc: Any = self.gate.accept(y, self._theta_f) if accept is None else accept
            if o.all(acc) and not self._gapped:
                tf_new = self._theta_f + self._alpha * (y - self._theta_f)
                e = -tf_new
                integ = o.minimum(o.maximum(self._integral + self.Ts * e, -self._i_max), self._i_max)
                de = (e - self._e_prev) / self.Ts
                self._d0, self._d1, self._d2 = self._d1, self._d2, de
                d_avg = (((0.0 + self._d0) + self._d1) + self._d2) / 3
                co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
                self._theta_f, self._integral, self._e_prev = tf_new, integ, e
                out: F = self.gate.guard(co)
                self._co = out
                return out
        else:
            acc = self.gate.accept(y, o.where(self._started, self._theta_f, y)) if accept is None else accept
        g = self._gap
        a = self._alpha
        alpha = o.where(g == 1.0, a, 1.0 - (1.0 - a) ** g) if self._gapped else a
        tf_new = o.where(self._started, self._theta_f + alpha * (y - self._theta_f), y)
        e = -tf_new
        gts = g * self.Ts if self._gapped else self.Ts
        igts = self._igap * self.Ts if self._gapped else self.Ts
        integ = o.minimum(o.maximum(self._integral + igts * e, -self._i_max), self._i_max)
        de = o.where(self._has_prev, (e - self._e_prev) / gts, 0.0)
        c, d0, d1, d2 = self._count, self._d0, self._d1, self._d2
        full = c >= 3
        n0 = o.where(full, d1, o.where(c == 0, de, d0))
        n1 = o.where(full, d2, o.where(c == 1, de, d1))
        n2 = o.where(full, de, o.where(c == 2, de, d2))
        cnt = o.minimum(c + 1, 3)
        d_avg = (((0.0 + n0) + n1) + n2) / cnt
        co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
        self._theta_f = o.where(acc, tf_new, self._theta_f)
        self._started = self._started | acc
        self._integral = o.where(acc, integ, self._integral)
        self._e_prev = o.where(acc, e, self._e_prev)
        self._has_prev = self._has_prev | acc
        self._d0, self._d1, self._d2 = o.where(acc, n0, d0), o.where(acc, n1, d1), o.where(acc, n2, d2)
        self._count = o.where(acc, cnt, c)
        if accept is None:
            self._gap = o.where(acc, 1.0, g + 1.0)
            self._igap = o.where(acc, 1.0, o.where(self.gate.failed, self._igap, self._igap + 1.0))
            self._gapped = o.any(self._gap > 1.0)
        self._steady = o.all(self._count >= 3) and o.all(self._has_prev) and o.all(self._started)
        out = self.gate.guard(o.where(acc, co, self._co))
        self._co = o.where(acc, out, self._co)
        return out


class PID(ControllerBase, PIDLaw[float, bool, int]):
    """The PID of one plant: :class:`PIDLaw` on plain floats, a :class:`~cwstab.controllers.base.Controller`.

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
    ops = FloatOps
    gate: SensorGate

    def __init__(self, settings: PIDSettings, tau_max: float, gate: GateParams | None = None) -> None:
        self._setup(settings, tau_max)
        if gate is None:
            gate = GateParams.from_settings(SafetySettings(), float(np.deg2rad(0.1)), self.Ts, self.tau_max)
        self.gate = SensorGate(gate)
        self.reset()

    @property
    def rejected_samples(self) -> int:
        """Roll readings the sensor gate rejected since reset."""
        return self.gate.rejected

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since reset."""
        return self.gate.failures

    def step(self, y: float, accept: bool | None = None) -> float:
        """Measured θ (rad) → torque command (N·m): finite and within ±τmax whatever ``y`` is.

        ``accept`` replaces the own gate's decision (``pid_ff``: the estimator's gate decides).
        """
        return self._law(as_reading(y), accept)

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
