"""The predictor-form wind-torque observer on x_a = (θ, θ', τw[, other wind states]) with its sensor gate.

Per sample k (see :mod:`cwstab.estimators.base` for the order a controller calls it in):

* :meth:`ObserverLaw.observe`: the sensor gate decides whether y(k) may be used (prediction
  θ̂(k)); the fed-forward estimate is low-passed, ``τf ← τf + α (τ̂w − τf)``;
* :meth:`ObserverLaw.update`: ``x̂(k+1) = A_a x̂ + B0_a τm(k−kd) + B1_a τm(k−kd−1) + L (y(k) − θ̂)``,
  the last term only when y(k) was accepted (a rejected reading: predict without the measurement
  update); the command history shifts in τm(k).

One implementation (issue 18): :class:`ObserverLaw` is written once over an ``ops`` namespace, the gate's
(:mod:`cwstab.safety`) extended by the vector operations below. :class:`DisturbanceObserver` is it for one plant
(:class:`SingleOps`: the states a ``(na,)`` array, the reading, decision and wind estimate plain floats and bools),
:class:`BatchObserver` for N rows (:class:`BatchOps`: ``(na, N)`` arrays, the batched MPC and ``pid_ff``'s). The
update is the same lines either way; its matrix–vector product is the namespace's (:meth:`SingleOps.matvec`: one
BLAS product, so the one plant's numbers are the ones it always had and equal the IMU estimator's with one angle
channel, bit for bit, tests/test_imu_estimator.py; :meth:`BatchOps.matvec`: summed term by term, so a row does
not depend on the batch). One plant is not the N = 1 array form for speed: numpy on one-element arrays costs
several times the float form per step (``bench/bench_law_step.py``; docs/architecture.md).
"""

from __future__ import annotations

import math
from typing import Any, Generic

import numpy as np

from cwstab.estimators.design import EstimatorDesign
from cwstab.realisation import Realisation, command
from cwstab.safety import ArrayOps, B, BatchGate, C, F, FloatOps, GateLaw, SensorGate, as_reading
from cwstab.validate import BoolArray, FloatArray, IntArray


class SingleOps(FloatOps):
    """:class:`~cwstab.safety.FloatOps` with the vector operations of the observer and the MPC, for one plant.

    A state vector is an ``(n,)`` array; a per-state column (``B0_a``, ``L``, ``γ``) multiplies a float as it is.
    """

    @staticmethod
    def matvec(M: FloatArray, x: FloatArray) -> FloatArray:
        """``M x`` for the plant's vector ``x`` (one BLAS product)."""
        return M @ x

    @staticmethod
    def dot(g: FloatArray, x: FloatArray) -> float:
        """``g · x`` for the plant's vector ``x``."""
        return float(g @ x)

    @staticmethod
    def col(v: FloatArray) -> FloatArray:
        """A per-state vector as it scales the plant's number (itself)."""
        return v

    @staticmethod
    def zeros(m: int) -> FloatArray:
        """A zero state vector of ``m`` entries."""
        return np.zeros(m)

    @staticmethod
    def finite_cols(x: FloatArray) -> bool:
        """Whether every entry of the vector is finite."""
        return all(math.isfinite(v) for v in x)

    @staticmethod
    def value(x: Any) -> float:
        """A law's number as a float."""
        return float(x)

    reading = staticmethod(as_reading)

    @staticmethod
    def flatnonzero(mask: bool) -> list[int]:
        """``[0]`` if ``mask`` else ``[]`` (the rows to act on)."""
        return [0] if mask else []

    @staticmethod
    def column(x: FloatArray, i: int) -> FloatArray:
        """The plant's vector (``i`` is 0)."""
        return x

    @staticmethod
    def item(x: Any, i: int) -> float:
        """The plant's number (``i`` is 0)."""
        return float(x)

    @staticmethod
    def put(x: Any, i: int, v: Any) -> Any:
        """``v`` in place of the plant's number (``i`` is 0)."""
        return v

    @staticmethod
    def copy(x: Any) -> Any:
        """A number is immutable: itself."""
        return x

    @staticmethod
    def bump(c: int, i: int) -> int:
        """The counter plus one (``i`` is 0)."""
        return c + 1


class BatchOps(ArrayOps):
    """:class:`~cwstab.safety.ArrayOps` with the vector operations of the observer and the MPC, for N rows.

    A state vector is an ``(n, N)`` array (one column per row); a per-state column multiplies the rows' ``(N,)``
    numbers as an ``(n, 1)`` column. The products are summed element-wise, term after term, in the order of the
    columns: a row's numbers do not depend on the other rows or on N (a BLAS product's blocking would;
    tests/test_batch.py).
    """

    @staticmethod
    def matvec(M: FloatArray, x: Any) -> FloatArray:
        """``M x`` per row: ``Σ_j M[:, j] x[j]`` summed in the order of ``j`` (``x`` holds ``(N,)`` rows)."""
        out = M[:, 0, None] * x[0]
        for j in range(1, M.shape[1]):
            out = out + M[:, j, None] * x[j]
        return np.asarray(out, dtype=float)

    @staticmethod
    def dot(g: FloatArray, x: Any) -> FloatArray:
        """``g · x`` per row: ``Σ_j g[j] x[j]`` summed in the order of ``j``."""
        out = g[0] * x[0]
        for j in range(1, g.size):
            out = out + g[j] * x[j]
        return np.asarray(out, dtype=float)

    @staticmethod
    def col(v: FloatArray) -> FloatArray:
        """A per-state vector as an ``(n, 1)`` column (it scales each row's number)."""
        return v[:, None]

    def zeros(self, m: int) -> FloatArray:
        """A zero state of ``m`` entries per row, ``(m, N)``."""
        return np.zeros((m, self.n))

    @staticmethod
    def finite_cols(x: FloatArray) -> BoolArray:
        """Per row: every entry of its column is finite."""
        return np.asarray(np.all(np.isfinite(x), axis=0))

    @staticmethod
    def value(x: Any) -> FloatArray:
        """A law's numbers as a float array."""
        return np.asarray(x, dtype=float)

    @staticmethod
    def reading(y: Any) -> FloatArray:
        """The rows' readings as a float array."""
        return np.asarray(y, dtype=float)

    @staticmethod
    def flatnonzero(mask: BoolArray) -> list[int]:
        """The rows where ``mask`` holds."""
        out: list[int] = np.flatnonzero(mask).tolist()
        return out

    @staticmethod
    def column(x: FloatArray, i: int) -> FloatArray:
        """Row ``i``'s vector."""
        return x[:, i]

    @staticmethod
    def item(x: Any, i: int) -> float:
        """Row ``i``'s number."""
        return float(x[i])

    @staticmethod
    def put(x: Any, i: int, v: Any) -> Any:
        """``x`` with row ``i`` set to ``v`` (in place)."""
        x[i] = v
        return x

    @staticmethod
    def copy(x: Any) -> Any:
        """A copy of the rows' numbers."""
        return x.copy()

    @staticmethod
    def bump(c: IntArray, i: int) -> IntArray:
        """The counters with row ``i``'s plus one (in place)."""
        c[i] += 1
        return c


class ObserverNumbers:
    """The numbers an observer's update runs on, taken from its design.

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


class ObserverLaw(ObserverNumbers, Generic[F, B, C]):
    """The wind-torque observer with its sensor gate — the one implementation, for one plant or N rows.

    Written over :attr:`ops` (:class:`SingleOps` or :class:`BatchOps`); the state ``x̂`` is ``(na,)`` or
    ``(na, N)``, the command history ``(nb,)`` or ``(nb, N)``, the wind estimate, reading and decision a float
    and a bool or one per row. Implements :class:`cwstab.estimators.base.Estimator`.
    """

    ops: Any
    design: EstimatorDesign
    gate: GateLaw[F, B, C]

    def reset(self) -> None:
        """Zero estimate, empty command history, gate cleared."""
        o = self.ops
        self._xh: FloatArray = o.zeros(self._na)
        self._buf: FloatArray = o.zeros(self._nb)  # τm(k−1), τm(k−2), …
        self._tf: Any = o.full(0.0, float)
        self._y: Any = o.full(math.nan, float)
        self._accepted: Any = o.full(False, bool)
        self._B0c, self._B1c = o.col(self._B0), o.col(self._B1)  # the commands' columns (L is read each update)
        self.gate.reset()

    @property
    def x_hat(self) -> FloatArray:
        """x̂(k) = (θ̂ rad, θ̂' rad/s, τ̂w N·m[, ṙ N·m/s]) (no copy)."""
        return self._xh

    @property
    def tau_w_hat(self) -> F:
        """The (filtered) wind-torque estimate fed forward at this sample, N·m."""
        out: F = self._tf
        return out

    @property
    def commands(self) -> FloatArray:
        """τm(k−1), τm(k−2), … (N·m; no copy)."""
        return self._buf

    def observe(self, y: F) -> B:
        """Gate reading ``y`` (rad) against θ̂(k) and advance the wind filter; True if accepted."""
        y = self.ops.reading(y)
        self._y = y
        self._accepted = accepted = self.gate.accept(y, self.ops.value(self._xh[0]))
        self._tf = self._tf + self._alpha * (self._xh[2] - self._tf)
        return accepted

    def guard(self, tau: F) -> F:
        """The gate's command guard (finite, within ±τmax, ramped to zero in a declared failure), N·m."""
        return self.gate.guard(tau)

    def update(self, tau: F) -> None:
        """x̂(k+1) with the guarded command ``tau`` (N·m) of this sample; shift the command history."""
        o = self.ops
        xh, buf, kd, acc = self._xh, self._buf, self._kd, self._accepted
        t0 = tau if kd == 0 else buf[kd - 1]
        xn = o.matvec(self._Aa, xh) + self._B0c * t0
        if o.all(acc):
            xn += o.col(self._L) * (self._y - xh[0])
        elif o.any(acc):  # some rows only (N rows): a rejected row's innovation is 0
            xn += o.col(self._L) * o.where(acc, self._y - xh[0], 0.0)
        if self._nb > kd:  # fractional delay: the older command still acts early in the interval
            xn += self._B1c * buf[kd]
        ok = o.finite_cols(xn)
        if not o.all(ok):
            # cannot happen with finite gains and guarded inputs; if it ever does, start over
            # from rest rather than let a NaN latch (the command was already guarded)
            xn = o.where(ok, xn, o.zeros(self._na))
            self._tf = o.where(ok, self._tf, 0.0)
        self._xh = xn
        if self._nb:
            buf[1:] = buf[:-1]  # numpy copies an overlapping source first: the same as with .copy()
            buf[0] = tau

    def linear_realisation(self) -> Realisation:
        """This observer's linear part (no gate; every reading accepted): see :func:`observer_realisation`."""
        return observer_realisation(self.design)


class DisturbanceObserver(ObserverLaw[float, bool, int]):
    """Wind-torque observer (pole placement or Kalman gain) of one plant: :class:`ObserverLaw` on :class:`SingleOps`.

    Parameters
    ----------
    design : EstimatorDesign
        Discrete model, gain, wind filter and gate numbers.
    """

    ops = SingleOps
    gate: SensorGate

    def __init__(self, design: EstimatorDesign) -> None:
        self.design = design
        self._take_observer(design)
        self.gate = SensorGate(design.gate)
        self.reset()


class BatchObserver(ObserverLaw[FloatArray, BoolArray, IntArray]):
    """The wind-torque observer of N rows (one design, one state per row): :class:`ObserverLaw` on :class:`BatchOps`.

    Parameters
    ----------
    design : EstimatorDesign
        Discrete model, gain, wind filter and gate numbers.
    n : int
        Rows.
    """

    gate: BatchGate

    def __init__(self, design: EstimatorDesign, n: int) -> None:
        self.design = design
        self.n = n
        self.ops = BatchOps(n)
        self._take_observer(design)
        self.gate = BatchGate(design.gate, n)
        self.reset()

    @property
    def xh(self) -> FloatArray:
        """x̂(k), ``(na, N)`` (no copy; the batched controllers' name, as the IMU estimator's)."""
        return self._xh

    @property
    def buf(self) -> FloatArray:
        """The command histories, ``(nb, N)`` (no copy)."""
        return self._buf

    @property
    def tf(self) -> FloatArray:
        """The fed-forward wind estimates, ``(N,)``."""
        out: FloatArray = self._tf
        return out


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
