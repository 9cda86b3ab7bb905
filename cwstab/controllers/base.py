"""The one controller interface every cwstab controller implements.

A controller runs at a fixed sample time: each :meth:`Controller.step` takes the measured
roll angle θ (rad) at sample k and returns the motor torque command τm(k) (N·m), already
saturated to ±τmax. It reaches the plant after the input delay. Whatever ``y`` is (NaN, ±inf,
1e30), the command is finite and within ±τmax: every controller runs its reading through the
sensor gate of :mod:`cwstab.safety` (docs/safety.md).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable


@runtime_checkable
class Controller(Protocol):
    """Discrete-time roll controller."""

    name: str
    """Short identifier, e.g. ``"pid"``, ``"mpc_unconstrained"``, ``"mpc_constrained"``."""
    Ts: float
    """Sample time, s."""

    def reset(self) -> None:
        """Return to the initial state (zero estimates, empty delay buffer, no counters)."""

    def step(self, y: float) -> float:
        """Take the measured roll angle (rad), return the saturated torque command (N·m)."""

    @property
    def tau_w_hat(self) -> float:
        """The wind-torque estimate used at the last step (feed-forward value), N·m; NaN if none."""

    @property
    def qp_fallbacks(self) -> int:
        """How many steps fell back from the QP to the saturated explicit law since reset."""

    @property
    def rejected_samples(self) -> int:
        """Roll readings the sensor gate rejected since reset (cwstab.safety)."""

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures (a run of rejections of ``failure_after_s``) since reset."""


class ControllerBase:
    """Defaults shared by controllers without an estimator or QP."""

    name: str = "controller"
    Ts: float = 0.1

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
