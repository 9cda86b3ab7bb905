"""The sensor gate every controller runs its roll reading through, and the command guard.

One reading per sample goes through :meth:`SensorGate.accept` before the estimator (or the PID's
filter) may use it; the command a law computes goes through :meth:`SensorGate.guard` before it
leaves the controller. Together they give the flight-safety contract of docs/safety.md: whatever
the sensor sends (NaN, ±inf, 1e30, a stuck value), the command is finite and within ±τmax, and
the controller re-acquires when good readings return. The exported C (``cwstab_controller.c``)
and the batched engine implement the same rules, step for step; the tests compare them.

The logic is plain Python on floats: it runs once per controller step in the closed-loop hot
loop, where numpy scalars would cost more than the arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cwstab.config import SafetySettings


def as_reading(y: object) -> float:
    """``y`` as a float; anything that is not one (an int beyond the float range, a string) is NaN."""
    try:
        return float(y)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return math.nan


STALE_FALSE_REJECT = 1e-9
"""Largest accepted probability, per sample, that a sensor at rest repeats itself long enough to be rejected."""
STALE_MAX_SAMPLES = 10
"""Longest derived stale run (samples); a sensor needing more cannot be told from one at rest: detection off."""


def repeat_probability(sigma: float, quantum: float, k: int) -> float:
    """Probability that ``k + 1`` consecutive readings of a sensor at rest are bit-identical.

    The reading is a constant true angle plus white Gaussian noise σ, rounded to the quantum q: the
    bin j is hit with probability ``P_j``, so ``k + 1`` equal readings in a row have probability
    ``Σ_j P_j^(k+1)``. The worst offset of the true angle within a bin is taken (its centre or its
    edge, the larger).

    Parameters
    ----------
    sigma : float
        Noise standard deviation, rad (> 0).
    quantum : float
        Quantisation step of the reading, rad (> 0).
    k : int
        Repeats (k + 1 identical readings), >= 1.
    """
    nb = math.ceil(8.0 * sigma / quantum) + 2
    worst = 0.0
    for c in (0.0, 0.5 * quantum):
        total = 0.0
        for j in range(-nb, nb + 1):
            lo = ((j - 0.5) * quantum - c) / (sigma * math.sqrt(2.0))
            hi = ((j + 0.5) * quantum - c) / (sigma * math.sqrt(2.0))
            pj = 0.5 * (math.erf(hi) - math.erf(lo))
            total += pj ** (k + 1)
        worst = max(worst, total)
    return worst


def stale_run_length(sigma: float, quantum: float) -> int:
    """The derived ``stale_samples``: repeats in a row that reject a reading, 0 = detection off.

    The rule (docs/safety.md): the smallest S >= 1 with ``repeat_probability(σ, q, S) <=``
    :data:`STALE_FALSE_REJECT` (a sensor at rest is wrongly rejected at most once per 1e9 samples);
    off (0) when σ = 0 (a noise-free reading repeats exactly) or when S would exceed
    :data:`STALE_MAX_SAMPLES` (σ ≲ q: a frozen sensor cannot be told from one at rest).

    Parameters
    ----------
    sigma : float
        Noise σ of the reading, rad.
    quantum : float
        Quantisation step of the reading, rad.
    """
    if not (sigma > 0.0 and quantum > 0.0 and math.isfinite(sigma) and math.isfinite(quantum)):
        return 0
    for k in range(1, STALE_MAX_SAMPLES + 1):
        if repeat_probability(sigma, quantum, k) <= STALE_FALSE_REJECT:
            return k
    return 0


@dataclass(frozen=True)
class GateParams:
    """The numbers of one controller's gate (what design.json and the C header carry).

    Attributes
    ----------
    theta_bound : float
        Readings with ``|y| >= theta_bound`` are rejected, rad (a reading at the bound is a sensor
        at its rail).
    gate : float
        Innovation gate, rad; 0 = none.
    reacquire : int
        Rejections in a row after which the innovation gate opens for the next reading.
    stale : int
        Bit-identical repeats in a row that reject a reading; 0 = off.
    fail_samples : int
        Rejections in a row that declare a sensor failure.
    ramp_step : float
        Largest change of the command per sample towards zero during a failure, N·m.
    tau_max : float
        Actuation limit, N·m.
    """

    theta_bound: float
    gate: float
    reacquire: int
    stale: int
    fail_samples: int
    ramp_step: float
    tau_max: float

    @classmethod
    def from_settings(cls, safety: SafetySettings, imu_sigma_rad: float, Ts: float, tau_max: float) -> GateParams:
        """Gate numbers for sample time ``Ts`` (s), IMU noise σ (rad) and limit ``tau_max`` (N·m)."""
        return cls(
            theta_bound=float(safety.theta_bound_rad),
            gate=float(safety.gate_rad(imu_sigma_rad)),
            reacquire=int(safety.reacquire_samples),
            stale=resolved_stale_samples(safety, imu_sigma_rad),
            fail_samples=max(1, math.ceil(safety.failure_after_s / Ts - 1e-9)),
            ramp_step=float(tau_max) * Ts / safety.failure_ramp_s,
            tau_max=float(tau_max),
        )


def resolved_stale_samples(safety: SafetySettings, imu_sigma_rad: float) -> int:
    """``safety.stale_samples``, or (−1) :func:`stale_run_length` of σ (rad) and ``reading_quantum_rad``."""
    if safety.stale_samples >= 0:
        return int(safety.stale_samples)
    return stale_run_length(float(imu_sigma_rad), float(safety.reading_quantum_rad))


class SensorGate:
    """Accept or reject each reading; keep the command finite, bounded and safe.

    Parameters
    ----------
    params : GateParams
        The gate's numbers.

    Attributes
    ----------
    rejected : int
        Readings rejected since reset.
    failures : int
        Declared sensor failures since reset.
    failed : bool
        A failure is declared now (cleared by the next accepted reading).
    """

    def __init__(self, params: GateParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Clear the counters and the history."""
        self.rejected = 0
        self.failures = 0
        self.failed = False
        self._run = 0  # rejections in a row
        self._same = 0  # bit-identical repeats in a row
        self._last_y = math.nan
        self._last_tau = 0.0

    @property
    def run(self) -> int:
        """Readings rejected in a row up to now."""
        return self._run

    def accept(self, y: float, y_pred: float) -> bool:
        """Whether reading ``y`` (rad) may be used, given the predicted reading ``y_pred`` (rad).

        Updates the counters; a False answer means: predict without a measurement update.
        """
        p = self.params
        ok = math.isfinite(y) and abs(y) < p.theta_bound
        if ok and p.stale > 0:
            self._same = self._same + 1 if y == self._last_y else 0
            self._last_y = y
            if self._same >= p.stale:
                ok = False
        if ok and p.gate > 0.0 and self._run < p.reacquire:
            r = y - y_pred
            # a non-finite prediction cannot gate: the reading is the better information
            if math.isfinite(r) and abs(r) > p.gate:
                ok = False
        elif ok and p.gate > 0.0 and p.stale > 0 and self._same > 0:
            ok = False  # the gate re-opens only for a fresh reading, not a repeat of a rejected one
        if ok:
            self._run = 0
            self.failed = False
            return True
        self._run += 1
        self.rejected += 1
        if not self.failed and self._run >= p.fail_samples:
            self.failed = True
            self.failures += 1
        return False

    def guard(self, tau: float) -> float:
        """The command that may leave the controller, from the law's ``tau`` (N·m).

        A non-finite ``tau`` is replaced by the last command; during a declared failure the
        command ramps to zero from the last one; the result is saturated to ±τmax.
        """
        p = self.params
        if not math.isfinite(tau):
            tau = self._last_tau
        if self.failed:
            last = self._last_tau
            tau = max(last - p.ramp_step, 0.0) if last > 0.0 else min(last + p.ramp_step, 0.0)
        tau = min(max(tau, -p.tau_max), p.tau_max)
        self._last_tau = tau
        return tau
