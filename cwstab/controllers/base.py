"""The one controller interface every cwstab controller implements, and the estimator + law composition.

A controller runs at a fixed sample time: each :meth:`Controller.step` takes the measured
roll angle θ (rad) at sample k and returns the motor torque command τm(k) (N·m), already
saturated to ±τmax. It reaches the plant after the input delay. Whatever ``y`` is (NaN, ±inf,
1e30), the command is finite and within ±τmax: every controller runs its reading through the
sensor gate of :mod:`cwstab.safety` (docs/safety.md) — a controller composed with an estimator
(:class:`EstimatorController`) through the estimator's, in the order of
:mod:`cwstab.estimators.base`.

Besides ``step``, the interface carries what the metrics read: the wind-torque estimate fed
forward (NaN without an estimator) and the three counters (:class:`Counters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from cwstab.estimators.base import Estimator
from cwstab.safety import SensorGate, as_reading


@dataclass(frozen=True)
class Counters:
    """What a controller counted since its last reset.

    Attributes
    ----------
    rejected_samples : int
        Roll readings the sensor gate rejected.
    sensor_failures : int
        Declared sensor failures (a run of rejections of ``failure_after_s``).
    qp_fallbacks : int
        Steps on which a QP failed and the saturated explicit law was applied (0 without a QP).
    """

    rejected_samples: int = 0
    sensor_failures: int = 0
    qp_fallbacks: int = 0


@runtime_checkable
class Controller(Protocol):
    """Discrete-time roll controller."""

    name: str
    """Short identifier, a name of :data:`cwstab.controllers.registry.CONTROLLERS`."""
    Ts: float
    """Sample time, s."""

    def reset(self) -> None:
        """Return to the initial state (zero estimates, empty delay buffer, no counters)."""

    def step(self, y: float) -> float:
        """Take the measured roll angle (rad), return the saturated torque command (N·m)."""

    @property
    def tau_w_hat(self) -> float:
        """The wind-torque estimate fed forward at the last step, N·m; NaN without an estimator."""

    @property
    def qp_fallbacks(self) -> int:
        """How many steps fell back from a QP to the saturated explicit law since reset (0 without a QP)."""

    @property
    def rejected_samples(self) -> int:
        """Roll readings the sensor gate rejected since reset (cwstab.safety)."""

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures (a run of rejections of ``failure_after_s``) since reset."""


class ControllerBase:
    """Defaults shared by controllers: no wind estimate, no QP, and :attr:`counters` from the three counts."""

    name: str = "controller"
    Ts: float = 0.1
    channels: tuple[str, ...] = ()
    """The IMU channels it reads each sample through :meth:`sense` (``imu0.angle`` ...); empty: the angle of
    :meth:`step` alone."""

    def sense(self, block: object) -> None:
        """Take the IMU samples of the last control period (``(ratio, len(channels))``); ignored without channels."""

    @property
    def tau_w_hat(self) -> float:
        """No wind estimate: NaN."""
        return math.nan

    @property
    def qp_fallbacks(self) -> int:
        """No QP: zero."""
        return 0

    @property
    def rejected_samples(self) -> int:
        """No gate: zero."""
        return 0

    @property
    def sensor_failures(self) -> int:
        """No gate: zero."""
        return 0

    @property
    def counters(self) -> Counters:
        """The three counters as one object."""
        return Counters(self.rejected_samples, self.sensor_failures, self.qp_fallbacks)


class EstimatorController(ControllerBase):
    """A control law composed with an :class:`~cwstab.estimators.base.Estimator`: its gate, its wind estimate.

    Subclasses implement :meth:`law`; :meth:`step` is the fixed order of :mod:`cwstab.estimators.base`.

    Parameters
    ----------
    estimator : Estimator
        The disturbance observer (with its sensor gate) this controller runs.
    """

    def __init__(self, estimator: Estimator) -> None:
        self.estimator = estimator
        self.Ts = estimator.Ts
        self.channels = tuple(getattr(estimator, "channels", ()))

    def sense(self, block: object) -> None:
        """Hand the IMU samples of the last control period to the estimator (when it reads channels)."""
        if self.channels:
            self.estimator.sense(block)  # type: ignore[attr-defined]

    def reset(self) -> None:
        """Reset the estimator (the law's own state: override and call this)."""
        self.estimator.reset()

    @property
    def gate(self) -> SensorGate:
        """The estimator's sensor gate."""
        return self.estimator.gate

    @property
    def tau_w_hat(self) -> float:
        """The (filtered) wind-torque estimate fed forward at the last step, N·m."""
        return self.estimator.tau_w_hat

    @property
    def rejected_samples(self) -> int:
        """Roll readings the estimator's sensor gate rejected since reset."""
        return self.estimator.gate.rejected

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since reset."""
        return self.estimator.gate.failures

    def law(self, y: float, accepted: bool) -> float:
        """The command before feed-forward and guard (N·m), from the estimator's state and, if accepted, ``y``."""
        raise NotImplementedError

    def step(self, y: float) -> float:
        """Measured θ (rad) → torque command (N·m): finite and within ±τmax whatever ``y`` is."""
        est = self.estimator
        y = as_reading(y)
        accepted = est.observe(y)
        tau = est.guard(self.law(y, accepted) - est.tau_w_hat)
        est.update(tau)
        return tau
