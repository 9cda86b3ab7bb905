"""The one estimator interface: gate and keep the reading, expose x̂ and the wind estimate, update with the command.

Modelled on do-mpc's ``Estimator.make_step``, split in two because the command of sample k may act
on the plant within the same interval (``kd = 0``) and because the sensor gate's decision must be
known before the command is guarded (docs/safety.md). Per sample k a controller composed with an
estimator does, in this order::

    accepted = est.observe(y)      # 0. sensor gate; advance the fed-forward wind filter
    u = law(est.x_hat, est.commands, est.tau_w_hat, y if accepted)   # 1.–3. the control law
    tau = est.guard(u - est.tau_w_hat)                               # 4. finite, within ±τmax, failure ramp
    est.update(tau)                # 5. x̂(k+1): predict, measurement update only if accepted

which is exactly the order the estimation-based MPC has always used, so its numbers do not change.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from cwstab.safety import SensorGate
from cwstab.validate import FloatArray


@runtime_checkable
class Estimator(Protocol):
    """A disturbance observer with its sensor gate."""

    Ts: float
    """Sample time, s."""
    gate: SensorGate
    """The sensor gate (its ``rejected`` and ``failures`` counters are the controller's)."""

    def reset(self) -> None:
        """Zero estimate, empty command history, gate cleared."""

    def observe(self, y: float) -> bool:
        """Gate reading ``y`` (rad) of this sample (kept for :meth:`update` when accepted); True if accepted."""

    @property
    def x_hat(self) -> FloatArray:
        """The state estimate x̂(k) = (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s]) used by the law at this sample (no copy)."""

    @property
    def tau_w_hat(self) -> float:
        """The wind-torque estimate fed forward at this sample (after the optional low-pass), N·m."""

    @property
    def commands(self) -> FloatArray:
        """The commands already sent, τm(k−1), τm(k−2), … (N·m; no copy)."""

    def guard(self, tau: float) -> float:
        """The command that may leave the controller (the gate's guard: finite, ±τmax, failure ramp), N·m."""

    def update(self, tau: float) -> None:
        """Advance to x̂(k+1) with the guarded command ``tau`` (N·m) sent at this sample."""
