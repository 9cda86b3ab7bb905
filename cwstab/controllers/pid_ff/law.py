"""The paper's PID plus the estimated-wind feed-forward: ``τm = sat(CO − τ̂w)``.

The law is the baseline :class:`~cwstab.controllers.pid.PID` (same gains, filter, anti-windup and
derivative); the wind-torque estimate τ̂w comes from the same disturbance observer the MPC runs
(:class:`~cwstab.estimators.observer.DisturbanceObserver`, designed at the PID's sample time on the
design model), and is subtracted from the PID's output exactly as the MPC subtracts it from its
plan. The observer's sensor gate is this controller's gate: a rejected reading leaves the PID's
state untouched and holds its previous output (the feed-forward keeps following the observer's
prediction); the command is guarded (finite, ±τmax, ramp to zero in a declared failure) as for
every controller (docs/safety.md). The first accepted reading after a declared sensor failure
restarts the PID's integral from zero: with the feed-forward carrying the wind, the integral's
steady state is zero, and what it held is stale after an outage the command was ramped out of
(measured: re-acquisition after a 10 s outage 180 samples instead of 314, after 60 s 278 instead of
411; bench/bench_recovery.py). Python only: the C export carries the MPC (docs/architecture.md).
"""

from __future__ import annotations

import math
from typing import Any, Generic

import numpy as np

from cwstab.controllers.base import Controller, EstimatorController
from cwstab.controllers.context import BuildContext
from cwstab.controllers.pid import PID
from cwstab.controllers.pid.law import PIDLaw
from cwstab.estimators.design import design_estimator
from cwstab.estimators.observer import DisturbanceObserver
from cwstab.realisation import Realisation, interconnect, static_gain
from cwstab.safety import B, C, F, GateParams


class FeedForwardLaw(Generic[F, B, C]):
    """The law of ``pid_ff`` given the estimator's decision — the one implementation, for one plant or N rows.

    An accepted reading steps the PID (its integral first restarted if a sensor failure was declared since the
    last accepted one); a rejected one holds the PID's state and output. Element-wise over the PID's ``ops``:
    :class:`PIDFeedForward` runs it on floats, :class:`cwstab.controllers.pid_ff.batch.BatchPIDFF` on N rows.
    """

    pid: PIDLaw[F, B, C]

    def _reset_law(self) -> None:
        self.pid.reset()
        self._failures_seen: Any = self.pid.ops.full(0, int)  # declared failures up to the last accepted reading

    def _ff_law(self, y: F, acc: B, failures: C) -> F:
        """The PID's output (N·m) before the feed-forward, from reading ``y`` (rad) the estimator's gate judged."""
        o, pid = self.pid.ops, self.pid
        fresh = acc & (failures > self._failures_seen)
        if o.any(fresh):
            pid._integral = o.where(fresh, 0.0, pid._integral)
            self._failures_seen = o.where(acc, failures, self._failures_seen)
        return pid._law(y, acc)


class PIDFeedForward(EstimatorController, FeedForwardLaw[float, bool, int]):
    """PID on the filtered roll angle + feed-forward of the observer's wind-torque estimate.

    Parameters
    ----------
    pid : PID
        The PID law (its own gate is bypassed: the estimator's gate decides).
    estimator : DisturbanceObserver
        The wind-torque observer at the PID's sample time.
    """

    name = "pid_ff"
    pid: PID

    def __init__(self, pid: PID, estimator: DisturbanceObserver) -> None:
        super().__init__(estimator)
        self.pid = pid
        self.reset()

    def reset(self) -> None:
        """Zero PID state and observer, gate cleared."""
        super().reset()
        self._reset_law()

    def law(self, y: float, accepted: bool) -> float:
        """The PID's output on an accepted reading (its integral restarted after a failure); else its last, N·m."""
        return self._ff_law(y, accepted, self.estimator.gate.failures)

    def linear_realisation(self) -> Realisation:
        """The linear ``pid_ff``: the PID's realisation and the observer's, ``τm = CO − τf⁺`` (no gate, no saturation).

        States ``(x̂, τf)`` of :func:`~cwstab.estimators.observer.observer_realisation` then the PID's; inputs
        ``theta`` and the commands the observer reads ``tau_m[k-j]``; output ``tau_m``.
        """
        est = self.estimator
        assert isinstance(est, DisturbanceObserver)  # as built (__init__'s type)
        obs = est.linear_realisation()
        law = self.pid.linear_realisation(output="co")
        ff = static_gain(np.array([[1.0, -1.0]]), ["co", "tau_f"], ["tau_m"], law.dt)
        return interconnect([obs, law, ff], outputs=["tau_m"])


def build_pid_ff(ctx: BuildContext) -> Controller:
    """``pid_ff``: the ``[pid]`` gains and the MPC's observer.

    The observer is the MPC design's (the gains of design.json with ``--design``) when the PID runs at
    the MPC's sample time, else one designed with the same ``[observer]`` settings at the PID's.
    """
    s = ctx.settings
    tau_max = s.wing.tau_max_Nm
    open_gate = GateParams(math.inf, 0.0, 0, 0, 2**62, 0.0, tau_max)  # the estimator's gate decides
    same_rate = math.isclose(s.pid.Ts, s.mpc.Ts, rel_tol=0.0, abs_tol=1e-12)
    est = ctx.design.estimator if same_rate else design_estimator(ctx.model, s, s.pid.Ts)
    return PIDFeedForward(PID(s.pid, tau_max, open_gate), DisturbanceObserver(est))
