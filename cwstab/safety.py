"""The sensor gate every controller runs its roll reading through, and the command guard.

One reading per sample goes through :meth:`SensorGate.accept` before the estimator (or the PID's
filter) may use it; the command a law computes goes through :meth:`SensorGate.guard` before it
leaves the controller. Together they give the flight-safety contract of docs/safety.md: whatever
the sensor sends (NaN, ±inf, 1e30, a stuck value), the command is finite and within ±τmax, and
the controller re-acquires when good readings return. The exported C (``cwstab_controller.c``)
implements the same rules, step for step; the tests compare them.

The gate is written once (:class:`GateLaw`), element-wise over one of two namespaces: :class:`FloatOps`
(plain Python floats, ints and bools: one plant, :class:`SensorGate`) and :class:`ArrayOps` (numpy arrays
of N rows: the batched engine's :class:`cwstab.controllers.batch_gate.BatchGate`). The same lines run in
both; the single run does not use N = 1 arrays because it runs once per controller step in the
closed-loop hot loop, where numpy on one-element arrays costs 20 times the float form (accept + guard
1.3 against 25 µs, ``bench/bench_law_step.py``; docs/architecture.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from cwstab.config import SafetySettings
from cwstab.validate import BoolArray, FloatArray, IntArray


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


class FloatOps:
    """The element-wise operations of the laws on one plant: plain Python floats, ints and bools.

    The laws written over an ``ops`` namespace (:class:`GateLaw`, the PID) take this one for a single run and
    :class:`ArrayOps` for N rows; each operation here is the one-element case of the numpy function of the same
    name, so both give the same numbers (IEEE double arithmetic either way).
    """

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        """``a`` if ``cond`` else ``b`` (both already evaluated, as :func:`numpy.where`'s)."""
        return a if cond else b

    @staticmethod
    def minimum(a: Any, b: Any) -> Any:
        """The smaller of two numbers (``min(a, b)``, written out: a third of the builtin's cost)."""
        return b if b < a else a

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        """The larger of two numbers (``max(a, b)``, written out)."""
        return b if b > a else a

    isfinite = staticmethod(math.isfinite)
    any = staticmethod(bool)
    all = staticmethod(bool)

    @staticmethod
    def full(value: Any, dtype: type) -> Any:
        """The initial value of a state (``dtype(value)``)."""
        return dtype(value)


class ArrayOps:
    """The element-wise operations of the laws on N rows: numpy arrays of shape (N,).

    Parameters
    ----------
    n : int
        Rows.
    """

    def __init__(self, n: int) -> None:
        self.n = n

    where = staticmethod(np.where)
    isfinite = staticmethod(np.isfinite)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def any(a: Any) -> bool:
        """Whether any row is True."""
        return bool(np.any(a))

    @staticmethod
    def all(a: Any) -> bool:
        """Whether every row is True."""
        return bool(np.all(a))

    def full(self, value: Any, dtype: type) -> Any:
        """The initial value of a state, one per row."""
        return np.full(self.n, value, dtype=np.int64 if dtype is int else dtype)


F = TypeVar("F", float, FloatArray)
"""A reading or a command: one float (a single run) or one per row (N rows)."""
B = TypeVar("B", bool, BoolArray)
"""A decision: one bool or one per row."""
C = TypeVar("C", int, IntArray)
"""A counter: one int or one per row."""


class GateLaw(Generic[F, B, C]):
    """Accept or reject each reading; keep the command finite, bounded and safe — the one implementation.

    Written element-wise over :attr:`ops` (:class:`FloatOps` for one plant, :class:`ArrayOps` for N rows), in
    the order of docs/safety.md; :class:`SensorGate` and :class:`cwstab.controllers.batch_gate.BatchGate` are
    this class with one namespace or the other.

    Attributes
    ----------
    params : GateParams
        The gate's numbers.
    rejected : int or (N,) int array
        Readings rejected since reset.
    failures : int or (N,) int array
        Declared sensor failures since reset.
    failed : bool or (N,) bool array
        A failure is declared now (cleared by the next accepted reading).
    run : int or (N,) int array
        Readings rejected in a row up to now.
    """

    ops: Any
    params: GateParams
    rejected: C
    failures: C
    failed: B
    run: C

    def reset(self) -> None:
        """Clear the counters and the history."""
        o = self.ops
        self.rejected = o.full(0, int)
        self.failures = o.full(0, int)
        self.failed = o.full(False, bool)
        self.run = o.full(0, int)  # rejections in a row
        self._same: Any = o.full(0, int)  # bit-identical repeats in a row
        self._last_y: Any = o.full(math.nan, float)
        self._last_tau: Any = o.full(0.0, float)

    def accept(self, y: F, y_pred: F) -> B:
        """Whether reading ``y`` (rad) may be used, given the predicted reading ``y_pred`` (rad).

        Updates the counters; a False answer means: predict without a measurement update.
        """
        o, p = self.ops, self.params
        yv: Any = y
        # element-wise on a bool or a bool array: ``x ^ True`` is not x; ``n * x`` is n where x, else 0
        ok: Any = o.isfinite(yv) & (abs(yv) < p.theta_bound)
        if p.stale > 0:  # only a usable reading counts as a repeat
            self._same = o.where(ok, (self._same + 1) * (yv == self._last_y), self._same)
            self._last_y = o.where(ok, yv, self._last_y)
            ok = ok & (self._same < p.stale)
        if p.gate > 0.0:
            r = yv - y_pred
            # a non-finite prediction cannot gate: the reading is the better information
            ok = ok & (((self.run < p.reacquire) & o.isfinite(r) & (abs(r) > p.gate)) ^ True)
            if p.stale > 0:  # the gate re-opens only for a fresh reading, not a repeat of a rejected one
                ok = ok & (((self.run >= p.reacquire) & (self._same > 0)) ^ True)
        out: B = ok
        if o.all(ok):  # the usual sample, every reading accepted: the runs end, the counters stay
            self.run = self.run * 0
            self.failed = self.failed & False
            return out
        rej = ok ^ True
        self.run = (self.run + 1) * rej
        self.rejected = self.rejected + rej
        failed: Any = self.failed & rej
        newly = rej & (failed ^ True) & (self.run >= p.fail_samples)
        self.failed = failed | newly
        self.failures = self.failures + newly
        return out

    def guard(self, tau: F) -> F:
        """The command that may leave the controller, from the law's ``tau`` (N·m).

        A non-finite ``tau`` is replaced by the last command; during a declared failure the
        command ramps to zero from the last one; the result is saturated to ±τmax.
        """
        o, p = self.ops, self.params
        last = self._last_tau
        t: Any = tau
        if not o.all(o.isfinite(t)):
            t = o.where(o.isfinite(t), t, last)
        if o.any(self.failed):
            ramp = o.where(last > 0.0, o.maximum(last - p.ramp_step, 0.0), o.minimum(last + p.ramp_step, 0.0))
            t = o.where(self.failed, ramp, t)
        t = o.minimum(o.maximum(t, -p.tau_max), p.tau_max)
        self._last_tau = t
        out: F = t
        return out


class SensorGate(GateLaw[float, bool, int]):
    """The sensor gate of one controller (:class:`GateLaw` on plain floats).

    Parameters
    ----------
    params : GateParams
        The gate's numbers.
    """

    ops = FloatOps

    def __init__(self, params: GateParams) -> None:
        self.params = params
        self.reset()


class BatchGate(GateLaw[FloatArray, BoolArray, IntArray]):
    """:class:`GateLaw` for N rows (numpy arrays, :class:`ArrayOps`): the same rules, the same lines (docs/safety.md).

    The batched laws (``controllers/<family>/batch.py``) and the IMU estimator's channels use it; it lives here,
    beside :class:`SensorGate`, so an estimator (floor 3) can run it.

    Parameters
    ----------
    params : GateParams
        The gate's numbers (one gate design for every row).
    n : int
        Rows.
    """

    def __init__(self, params: GateParams, n: int) -> None:
        self.params = params
        self.n = n
        self.ops = ArrayOps(n)
        self.reset()
