"""The batched closed loop: N simple plants, their sensor gates and controllers stepped at once as arrays.

The same closed loop as :func:`cwstab.simulate.closed_loop.simulate` with :class:`SimplePlant`, for N plants
with their own J, K, B, Td, IMU-noise seed and (optionally) their own disturbance, each row of every array
being one sample of an ensemble. The controllers share one design (the design model is the same for the whole
ensemble; the plants differ), their state is per row. Same trajectories as the single-run simulator for the
same plant and seed (tests/test_batch.py checks 1e-9 relative on a sample of plants, all three controllers).

Public API
----------
``PlantBatch(J, K, B, Td)``
    The N plants' parameters (arrays, SI); ``PlantBatch.from_models([...])``, ``.model(i)``.
``BatchSimplePlant(plants, Ts, tau_max, substeps=20)``
    Exact ZOH per plant, fractional delay per plant (the same piece split as ``SimplePlant``),
    ``reset(tau_w, n_samples, sigma_rad, seeds) -> y0``, ``advance(tau) -> y``, ``.theta``, ``.applied``.
``BatchGate(params, n)``
    :class:`cwstab.safety.SensorGate`, vectorised, same rules in the same order.
``BatchPID(settings, tau_max, gate, n)``, ``BatchMPC(design, n, constrained=False)``
    ``reset()``, ``step(y) -> tau`` on (N,) arrays; counters ``rejected``, ``failures``, ``qp_fallbacks`` (N,).
``make_batch_controller(name, design_model, settings, n)``
    ``"pid"``, ``"mpc_unconstrained"`` or ``"mpc_constrained"`` (DAQP).
``simulate_batch(controller, plant, tau_w, duration_s, sigma_rad, seeds, *, edges=(), scenario="")``
    → :class:`BatchResult` (arrays (N, n) at the controller rate).
``run_batch(name, design_model, settings, plants, scenario, seeds, tau_w=None)``
    The one call: build controller and plant, simulate the scenario (``tau_w`` overrides its disturbance,
    e.g. per-sample turbulence, see :func:`cwstab.simulate.turbulence.batch_torque`).
``cwstab.metrics_batch.batch_metrics(result, spec=None) -> dict[str, ndarray]``
    Every metric of ``metrics.csv`` (plus the gate's counters and the RMS torque) per row, computed as
    :func:`cwstab.metrics.compute_metrics` does (in its own module: metrics imports the simulator).

Arrays are time-major, (n, N): axis 0 is time, axis 1 the rows. Disturbance functions (``BatchTorqueFn``)
take times (n,) or (n, N) and return τw in N·m (see its docstring): a named scenario's ``tau_w`` works unchanged.

Determinism: every per-row quantity is computed with element-wise operations only (no BLAS reductions across
rows), so a row's trajectory does not depend on N or on which rows share its chunk; the constrained MPC's
QP is solved row by row. Element-wise numpy arithmetic in the same order as the scalar code is what makes
the trajectories equal to the single-run ones to rounding.

Constrained MPC: the unconstrained optimum ``U* = K_full F`` is the QP's optimum whenever it satisfies every
input and output bound (σ = 0, no bound active; the QP is strictly convex). Rows where it does (checked
vectorised, with a 1e-9 margin) take the explicit law; only the others are solved with DAQP (one warm-started
:class:`~cwstab.controllers.qp_daqp.DaqpQP` workspace per controller), as in flight. ``qp_solves`` counts them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cwstab.config import PIDSettings, Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc, gate_params
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.safety import GateParams
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray, check_int, check_scalar

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
BatchTorqueFn = Callable[[FloatArray], FloatArray]
"""τw(t), N·m, element-wise on an array of times. A function with the attribute ``per_row = True`` is a
per-row disturbance: times (n,) or (n, N) give (n, N), column i for row i."""


@dataclass(frozen=True, eq=False)
class PlantBatch:
    """Parameters of N plants (the rows of an ensemble).

    Attributes
    ----------
    J, K, B, Td : (N,) arrays
        Inertia kg·m² (> 0), stiffness N·m/rad (>= 0), damping N·m·s/rad (>= 0), input delay s (>= 0).
    """

    J: FloatArray
    K: FloatArray
    B: FloatArray
    Td: FloatArray

    def __post_init__(self) -> None:
        arrs = [np.atleast_1d(np.asarray(getattr(self, k), dtype=float)) for k in ("J", "K", "B", "Td")]
        n = arrs[0].size
        for name, a in zip(("J", "K", "B", "Td"), arrs, strict=True):
            if a.shape != (n,):
                raise ConfigError(f"plants.{name}: expected shape ({n},), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"plants.{name}: expected finite values")
            object.__setattr__(self, name, a)
        if np.any(self.J <= 0):
            raise ConfigError("plants.J: expected > 0 for every plant")
        for name in ("K", "B", "Td"):
            if np.any(getattr(self, name) < 0):
                raise ConfigError(f"plants.{name}: expected >= 0 for every plant")

    @classmethod
    def from_models(cls, models: Sequence[RollModel]) -> PlantBatch:
        """Stack RollModels (each with a delay)."""
        return cls(
            np.array([m.J for m in models]),
            np.array([m.K for m in models]),
            np.array([m.B for m in models]),
            np.array([m.delay for m in models]),
        )

    @property
    def n(self) -> int:
        """Number of plants."""
        return int(self.J.size)

    def model(self, i: int) -> RollModel:
        """Plant ``i`` as a RollModel."""
        return RollModel(float(self.J[i]), float(self.K[i]), float(self.B[i]), float(self.Td[i]))

    def take(self, rows: IntArray | slice) -> PlantBatch:
        """The plants of ``rows``."""
        return PlantBatch(self.J[rows], self.K[rows], self.B[rows], self.Td[rows])


def _expm_batch(M: FloatArray) -> FloatArray:
    """e^M for a stack of small matrices (N, m, m): Taylor series of order 18 with scaling and squaring.

    The scaling makes ``max ||M||_1 / 2^s <= 1/4``, where the truncation error of the series is below
    1e-24 relative, i.e. the result is exact to rounding (vectorised; scipy's expm loops in Python).
    """
    norm = float(np.max(np.abs(M).sum(axis=1))) if M.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    A = M / (2.0**s)
    n = M.shape[-1]
    E = np.broadcast_to(np.eye(n), M.shape).copy()
    term = E.copy()
    for i in range(1, 19):
        term = (term @ A) / i
        E += term
    for _ in range(s):
        E = E @ E
    return E


def _zoh_batch(J: FloatArray, K: FloatArray, B: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-plant ``(e^{A h}, Γ(h))`` of x = (θ, θ'): (N, 2, 2) and (N, 2), from one augmented exponential."""
    n = J.size
    M = np.zeros((n, 3, 3))
    M[:, 0, 1] = 1.0
    M[:, 1, 0] = -K / J
    M[:, 1, 1] = -B / J
    M[:, 1, 2] = 1.0 / J
    E = _expm_batch(M * h[:, None, None])
    return E[:, :2, :2].copy(), E[:, :2, 2].copy()


def noise_batch(sigma_rad: float, seeds: IntArray, n: int) -> FloatArray:
    """Per-row IMU noise, (n, N) rad: column i is what ``ImuNoise(sigma, seeds[i]).draw(n)`` gives."""
    out = np.zeros((n, seeds.size))
    if sigma_rad == 0.0:
        return out
    for i, s in enumerate(seeds.tolist()):
        out[:, i] = sigma_rad * np.random.default_rng(int(s)).standard_normal(n)
    return out


class BatchSimplePlant:
    """N copies of :class:`cwstab.simulate.plant.SimplePlant`, one per row, advanced together.

    Parameters
    ----------
    plants : PlantBatch
        The plants' J, K, B, Td.
    Ts : float
        Controller sample time, s.
    tau_max : float
        Actuator limit, N·m.
    substeps : int
        Sub-steps per sample (the piece containing the fractional delay's switch is split in two).
    """

    name = "simple"

    def __init__(self, plants: PlantBatch, Ts: float, tau_max: float, substeps: int = 20) -> None:
        self.plants = plants
        self.Ts = check_scalar("Ts", Ts, low=0.0, low_open=True)
        self.tau_max = check_scalar("wing.tau_max_Nm", tau_max, low=0.0, low_open=True)
        S = check_int("sim.substeps", substeps, low=1)
        N = plants.n
        Td = plants.Td
        kd = np.floor(Td / self.Ts + 1e-9).astype(np.int64)
        frac = Td - kd * self.Ts
        frac = np.where(frac < 1e-9 * self.Ts, 0.0, frac)
        self.kd, self.frac = kd, frac
        grid = np.linspace(0.0, self.Ts, S + 1)
        # S + 1 pieces per plant: the S equal ones with the one holding the switch split (a zero-length
        # piece at the end when there is no split, as SimplePlant then has S pieces)
        dist = np.min(np.abs(grid[None, :] - frac[:, None]), axis=1)
        split = (frac > 0.0) & (dist > 1e-9 * self.Ts)
        bounds = np.empty((N, S + 2))
        bounds[:, : S + 1] = grid
        bounds[:, S + 1] = np.where(split, frac, self.Ts)
        bounds.sort(axis=1)
        lengths = np.diff(bounds, axis=1)
        before = bounds[:, 1:] <= (frac + 1e-12 * self.Ts)[:, None]
        h_eq = np.full(N, grid[1] - grid[0])
        E_eq, G_eq = _zoh_batch(plants.J, plants.K, plants.B, h_eq)
        # split plants: piece q = [grid[q], f] (a) and q + 1 = [f, grid[q+1]] (b); others: no a/b pieces
        q = np.where(split, np.searchsorted(grid, frac) - 1, S + 1)
        qc = np.minimum(q, S - 1)
        rows = np.arange(N)
        la = np.where(split, lengths[rows, qc], 0.0)
        lb = np.where(split, lengths[rows, qc + 1], 0.0)
        E_a, G_a = _zoh_batch(plants.J, plants.K, plants.B, la)
        E_b, G_b = _zoh_batch(plants.J, plants.K, plants.B, lb)
        first = q
        Phi = np.broadcast_to(np.eye(2), (N, 2, 2)).copy()
        M = np.zeros((N, 2, S + 1))
        for j in range(S, -1, -1):
            is_a: BoolArray = np.equal(first, j)
            is_b: BoolArray = np.equal(first + 1, j)
            is_empty = (~split) & (j == S)
            Ej = np.where(is_a[:, None, None], E_a, np.where(is_b[:, None, None], E_b, E_eq))
            Gj = np.where(is_a[:, None], G_a, np.where(is_b[:, None], G_b, G_eq))
            Ej = np.where(is_empty[:, None, None], np.eye(2), Ej)
            Gj = np.where(is_empty[:, None], 0.0, Gj)
            M[:, :, j] = np.einsum("nij,nj->ni", Phi, Gj)
            Phi = np.einsum("nij,njk->nik", Phi, Ej)
        self.Phi = Phi
        self.M = M
        self._b_old = np.einsum("nij,nj->ni", M, before.astype(float))
        self._b_new = np.einsum("nij,nj->ni", M, (~before).astype(float))
        # the same pieces regrouped for the disturbance: the S grid pieces (midpoints shared by every
        # plant; zero weight on a split one) and each split plant's two pieces (its own midpoints)
        g = np.arange(S)
        layout = np.where(split[:, None] & (g[None, :] > q[:, None]), g[None, :] + 1, g[None, :])
        Meq = np.take_along_axis(M, np.broadcast_to(layout[:, None, :], (N, 2, S)), axis=2)
        Meq = np.where((split[:, None] & (g[None, :] == q[:, None]))[:, None, :], 0.0, Meq)
        self._Meq = Meq
        self._q = np.where(split, q, 0)
        self._grid_mid = grid[:-1] + 0.5 * np.diff(grid)
        self._split = split
        self._Ma = np.where(split[:, None], M[rows, :, qc], 0.0)
        self._Mb = np.where(split[:, None], M[rows, :, qc + 1], 0.0)
        self._mid_a = np.where(split, grid[qc] + 0.5 * la, 0.0)
        self._mid_b = np.where(split, frac + 0.5 * lb, 0.0)
        self._frac_pos = frac > 0.0
        self._rows = np.arange(N)
        self._same_kd = bool(np.all(kd == kd[0])) if N else True
        self._kd_max = int(kd.max()) if N else 0
        self._flat_off = self._rows - kd * N
        self._W0 = np.zeros((0, N))
        self._W1 = np.zeros((0, N))
        self._noise = np.zeros((1, N))
        self._hist = np.zeros((1, N))
        self._k = 0
        self._th = np.zeros(N)
        self._om = np.zeros(N)
        self._applied = np.zeros(N)

    @property
    def n(self) -> int:
        """Number of plants (rows)."""
        return self.plants.n

    def reset(self, tau_w: BatchTorqueFn, n_samples: int, sigma_rad: float, seeds: IntArray) -> FloatArray:
        """Rest state, no past commands; disturbance and noise for ``n_samples`` intervals; measured θ(0), rad."""
        n = check_int("n_samples", n_samples, low=1)
        N = self.n
        seeds = np.asarray(seeds, dtype=np.int64)
        if seeds.shape != (N,):
            raise ConfigError(f"seeds: expected {N} noise seeds, got shape {seeds.shape}")
        tk = np.arange(n) * self.Ts
        Meq = self._Meq
        if not getattr(tau_w, "per_row", False):  # the same disturbance for every row
            w_eq = np.asarray(tau_w(tk[:, None] + self._grid_mid[None, :]), dtype=float)
            W0 = w_eq @ Meq[:, 0, :].T
            W1 = w_eq @ Meq[:, 1, :].T
        else:
            W0 = np.zeros((n, N))
            W1 = np.zeros((n, N))
            for j, m in enumerate(self._grid_mid.tolist()):
                w = np.broadcast_to(np.asarray(tau_w(tk + m), dtype=float), (n, N))
                W0 += w * Meq[:, 0, j]
                W1 += w * Meq[:, 1, j]
        if np.any(self._split) and getattr(tau_w, "constant_on_pieces", False) and not getattr(tau_w, "per_row", False):
            # τw is constant over every grid piece (steps on the piece grid): the split pieces see the grid
            # piece's value, exactly, so their weights fold into that column
            Mf = np.zeros_like(Meq)
            rows = np.flatnonzero(self._split)
            Mf[rows, :, self._q[rows]] = self._Ma[rows] + self._Mb[rows]
            W0 += w_eq @ Mf[:, 0, :].T
            W1 += w_eq @ Mf[:, 1, :].T
        elif np.any(self._split):  # the split pieces (zero weights on the rows without a split)
            for mid, Mx in ((self._mid_a, self._Ma), (self._mid_b, self._Mb)):
                w = np.asarray(tau_w(np.asarray(tk[:, None] + mid[None, :], dtype=float)), dtype=float)
                W0 += w * Mx[:, 0]
                W1 += w * Mx[:, 1]
        self._W0 = W0
        self._W1 = W1
        self._noise = noise_batch(float(sigma_rad), seeds, n + 1)
        self._hist = np.zeros((n, N))
        self._k = 0
        self._th = np.zeros(N)
        self._om = np.zeros(N)
        self._applied = np.zeros(N)
        return np.asarray(self._noise[0].copy(), dtype=float)

    def _delayed(self, k: int, lag: int) -> FloatArray:
        """Commands sent ``kd + lag`` samples before sample k, per row (0 before the first)."""
        if self._same_kd:
            j = k - int(self.kd[0]) - lag
            return self._hist[j].copy() if j >= 0 else np.zeros(self.n)
        if k - self._kd_max - lag >= 0:  # every row has a past command: one flat gather
            return np.asarray(self._hist.ravel().take(k * self.n + self._flat_off - lag * self.n), dtype=float)
        idx = k - self.kd - lag
        vals = self._hist[np.maximum(idx, 0), self._rows]
        return np.asarray(np.where(idx >= 0, vals, 0.0), dtype=float)

    def advance(self, tau_cmd: FloatArray) -> FloatArray:
        """One sample with commands ``tau_cmd`` (N·m, clipped to ±τmax); measured θ one sample later, rad."""
        k = self._k
        tm = self.tau_max
        self._hist[k] = np.minimum(np.maximum(tau_cmd, -tm), tm)
        new = self._delayed(k, 0)
        old = self._delayed(k, 1)
        self._applied = np.where(self._frac_pos, old, new)
        P, bo, bn = self.Phi, self._b_old, self._b_new
        th, om = self._th, self._om
        th2 = P[:, 0, 0] * th + P[:, 0, 1] * om + self._W0[k] + bo[:, 0] * old + bn[:, 0] * new
        om2 = P[:, 1, 0] * th + P[:, 1, 1] * om + self._W1[k] + bo[:, 1] * old + bn[:, 1] * new
        self._th, self._om = th2, om2
        self._k = k + 1
        return np.asarray(th2 + self._noise[k + 1], dtype=float)

    @property
    def theta(self) -> FloatArray:
        """True roll angles now, rad."""
        return self._th

    @property
    def applied(self) -> FloatArray:
        """Torques applied at the start of the last interval, N·m."""
        return self._applied


class BatchGate:
    """:class:`cwstab.safety.SensorGate` for N rows: the same rules, in the same order (docs/safety.md)."""

    def __init__(self, params: GateParams, n: int) -> None:
        self.params = params
        self.n = n
        self.reset()

    def reset(self) -> None:
        """Clear the counters and the history."""
        n = self.n
        self.rejected = np.zeros(n, dtype=np.int64)
        self.failures = np.zeros(n, dtype=np.int64)
        self.failed = np.zeros(n, dtype=bool)
        self.run = np.zeros(n, dtype=np.int64)
        self._same = np.zeros(n, dtype=np.int64)
        self._last_y = np.full(n, math.nan)
        self._last_tau = np.zeros(n)

    def accept(self, y: FloatArray, y_pred: FloatArray) -> BoolArray:
        """Which readings may be used (rad; predicted readings rad); updates the counters."""
        p = self.params
        ok = np.isfinite(y) & (np.abs(y) <= p.theta_bound)
        if p.stale > 0:
            same = np.where(y == self._last_y, self._same + 1, 0)
            self._same = np.where(ok, same, self._same)
            self._last_y = np.where(ok, y, self._last_y)
            ok &= self._same < p.stale
        if p.gate > 0.0:
            r = y - y_pred
            ok &= ~((self.run < p.reacquire) & np.isfinite(r) & (np.abs(r) > p.gate))
        rej = ~ok
        self.run = np.where(ok, 0, self.run + 1)
        self.rejected += rej
        self.failed &= rej
        newly = rej & ~self.failed & (self.run >= p.fail_samples)
        self.failed |= newly
        self.failures += newly
        return ok

    def guard(self, tau: FloatArray) -> FloatArray:
        """The commands that may leave the controllers (N·m): finite, ramped in a failure, within ±τmax."""
        p = self.params
        last = self._last_tau
        if not np.isfinite(tau).all():
            tau = np.where(np.isfinite(tau), tau, last)
        if self.failed.any():
            ramp = np.where(last > 0.0, np.maximum(last - p.ramp_step, 0.0), np.minimum(last + p.ramp_step, 0.0))
            tau = np.where(self.failed, ramp, tau)
        tau = np.minimum(np.maximum(tau, -p.tau_max), p.tau_max)
        self._last_tau = tau
        return np.asarray(tau, dtype=float)


class BatchPID:
    """:class:`cwstab.controllers.pid.PID` for N rows (same gains, one state per row)."""

    name = "pid"

    def __init__(self, settings: PIDSettings, tau_max: float, gate: GateParams, n: int) -> None:
        self.settings = settings
        self.Ts = settings.Ts
        self.tau_max = float(tau_max)
        self.n = n
        tf = settings.filter_tau_s
        self._alpha = self.Ts / (tf + self.Ts) if tf > 0 else 1.0
        self._i_max = self.tau_max / settings.Ki if settings.Ki > 0 else np.inf
        self.gate = BatchGate(gate, n)
        self.reset()

    def reset(self) -> None:
        """Zero filter, integral and derivative history."""
        n = self.n
        self._started = np.zeros(n, dtype=bool)
        self._theta_f = np.zeros(n)
        self._integral = np.zeros(n)
        self._e_prev = np.zeros(n)
        self._has_prev = np.zeros(n, dtype=bool)
        self._d = np.zeros((3, n))  # derivative history, oldest first (unfilled slots 0)
        self._count = np.zeros(n, dtype=np.int64)
        self._co = np.zeros(n)
        self._steady = False
        self.gate.reset()
        self.qp_fallbacks = np.zeros(n, dtype=np.int64)
        self.qp_solves = 0

    @property
    def rejected(self) -> IntArray:
        """Readings rejected per row since reset."""
        return self.gate.rejected

    @property
    def failures(self) -> IntArray:
        """Declared sensor failures per row since reset."""
        return self.gate.failures

    @property
    def tau_w_hat(self) -> FloatArray:
        """No wind estimate: NaN."""
        return np.full(self.n, math.nan)

    def step(self, y: FloatArray, accept: BoolArray | None = None) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,)).

        ``accept`` replaces this PID's own gate decision (``pid_ff``: the estimator's gate decides).
        """
        s = self.settings
        if self._steady:  # every row past its first three accepted readings: no first-sample branches
            acc = self.gate.accept(y, self._theta_f) if accept is None else accept
            if acc.all():
                tf_new = self._theta_f + self._alpha * (y - self._theta_f)
                e = -tf_new
                integ = np.minimum(np.maximum(self._integral + self.Ts * e, -self._i_max), self._i_max)
                de = (e - self._e_prev) / self.Ts
                d = self._d
                d[0], d[1], d[2] = d[1], d[2], de
                d_avg = (((0.0 + d[0]) + d[1]) + d[2]) / 3
                co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
                self._theta_f, self._integral, self._e_prev = tf_new, integ, e
                out = self.gate.guard(co)
                self._co = out
                return out
        else:
            acc = self.gate.accept(y, np.where(self._started, self._theta_f, y)) if accept is None else accept
        tf_new = np.where(self._started, self._theta_f + self._alpha * (y - self._theta_f), y)
        e = -tf_new
        integ = np.minimum(np.maximum(self._integral + self.Ts * e, -self._i_max), self._i_max)
        de = np.where(self._has_prev, (e - self._e_prev) / self.Ts, 0.0)
        c = self._count
        d0, d1, d2 = self._d
        full = c >= 3
        n0 = np.where(full, d1, np.where(c == 0, de, d0))
        n1 = np.where(full, d2, np.where(c == 1, de, d1))
        n2 = np.where(full, de, np.where(c == 2, de, d2))
        cnt = np.minimum(c + 1, 3)
        d_avg = (((0.0 + n0) + n1) + n2) / cnt
        co = s.Kp * e + s.Ki * integ + s.Kd * d_avg
        self._theta_f = np.where(acc, tf_new, self._theta_f)
        self._started |= acc
        self._integral = np.where(acc, integ, self._integral)
        self._e_prev = np.where(acc, e, self._e_prev)
        self._has_prev |= acc
        self._d = np.where(acc[None, :], np.stack([n0, n1, n2]), self._d)
        self._count = np.where(acc, cnt, c)
        self._steady = bool(np.all(self._count >= 3) and self._has_prev.all() and self._started.all())
        out = self.gate.guard(np.where(acc, co, self._co))
        self._co = np.where(acc, out, self._co)
        return out


class BatchMPC:
    """:class:`cwstab.controllers.mpc.EstimationMPC` for N rows (one design, one observer state per row).

    Parameters
    ----------
    design : EstimationMPCDesign
        The shared design.
    n : int
        Rows.
    constrained : bool
        Solve the QP (DAQP) where a bound is active; otherwise the explicit law.
    """

    def __init__(self, design: EstimationMPCDesign, n: int, constrained: bool = False) -> None:
        self.design = design
        self.n = n
        self.name = "mpc_constrained" if constrained else "mpc_unconstrained"
        self.Ts = design.Ts
        dm = design.dm
        self._nb = dm.n_buffer
        self._kd = dm.kd
        self._Aa = design.aug.A
        self._B0 = design.aug.B0
        self._B1 = design.aug.B1
        self._L = design.observer.L
        self._Phi = design.mpc.Phi
        self._gamma = design.mpc.gamma
        self._k = design.mpc.k_first
        self._alpha = design.wind_alpha
        self._gain_z = design.mpc.gain_z
        self._gain_w = design.mpc.gain_w
        self.constrained = constrained
        self._qp = None
        if constrained:
            from cwstab.controllers.qp_daqp import DaqpQP

            self._qp = DaqpQP(design.qp)
        self.gate = BatchGate(design.gate, n)
        self.reset()

    def reset(self) -> None:
        """Zero estimates, empty command buffers, zero counters."""
        n = self.n
        self._xh = np.zeros((3, n))
        self._buf = np.zeros((max(self._nb, 1), n))
        self._tf = np.zeros(n)
        self.qp_fallbacks = np.zeros(n, dtype=np.int64)
        self.qp_solves = 0
        self.gate.reset()

    @property
    def rejected(self) -> IntArray:
        """Readings rejected per row since reset."""
        return self.gate.rejected

    @property
    def failures(self) -> IntArray:
        """Declared sensor failures per row since reset."""
        return self.gate.failures

    @property
    def tau_w_hat(self) -> FloatArray:
        """The (filtered) wind-torque estimates fed forward at the last step, N·m."""
        return self._tf

    def _free_response(self) -> FloatArray:
        """F (Np, N), element-wise in the order of ``Φ z + γ τf``."""
        Phi = self._Phi
        z = [self._xh[0], self._xh[1], *(self._buf[i] for i in range(self._nb))]
        F = Phi[:, 0, None] * z[0]
        for j in range(1, len(z)):
            F = F + Phi[:, j, None] * z[j]
        return np.asarray(F + self._gamma[:, None] * self._tf, dtype=float)

    def _explicit(self, F: FloatArray) -> FloatArray:
        k = self._k
        u = k[0] * F[0]
        for j in range(1, k.size):
            u = u + k[j] * F[j]
        return np.asarray(u, dtype=float)

    def step(self, y: FloatArray) -> FloatArray:
        """Measured θ (rad, (N,)) → torque commands (N·m, (N,))."""
        xh = self._xh
        acc = self.gate.accept(y, xh[0])
        self._tf = self._tf + self._alpha * (xh[2] - self._tf)
        tau = self.gate.guard(self._law(y, acc) - self._tf)
        buf, kd, A, B0, B1, L = self._buf, self._kd, self._Aa, self._B0, self._B1, self._L
        t0 = tau if kd == 0 else buf[kd - 1]
        all_acc = bool(acc.all())
        innov = y - xh[0] if all_acc else np.where(acc, y - xh[0], 0.0)
        xn = []
        for i in range(3):
            v = A[i, 0] * xh[0] + A[i, 1] * xh[1] + A[i, 2] * xh[2] + B0[i] * t0
            v = v + L[i] * innov if all_acc else np.where(acc, v + L[i] * innov, v)
            if self._nb > kd:
                v = v + B1[i] * buf[kd]
            xn.append(v)
        new = np.stack(xn)
        bad = ~np.all(np.isfinite(new), axis=0)
        if np.any(bad):
            new[:, bad] = 0.0
            self._tf = np.where(bad, 0.0, self._tf)
        self._xh = new
        if self._nb:
            buf[1:] = buf[:-1].copy()
            buf[0] = tau
        return tau

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        """The command before feed-forward and guard, N·m (the MPC plan's first move)."""
        if self.constrained:
            F = self._free_response()
            return self._constrained(F, self._explicit(F))
        # u = k·(Φ z + γ τf) in its state-feedback form (the same law, summed in another order)
        xh, gz = self._xh, self._gain_z
        u = gz[0] * xh[0] + gz[1] * xh[1]
        for j in range(self._nb):
            u = u + gz[2 + j] * self._buf[j]
        return np.asarray(u + self._gain_w * self._tf, dtype=float)

    def _constrained(self, F: FloatArray, u: FloatArray) -> FloatArray:
        """Explicit law where no bound is active, DAQP elsewhere; fallbacks counted per row."""
        qp = self.design.qp
        tf = self._tf
        finite = np.all(np.isfinite(F), axis=0) & np.isfinite(tf)
        self.qp_fallbacks += ~finite
        Kf = self.design.mpc.K_full
        v = np.zeros_like(F)
        for j in range(Kf.shape[1]):
            v = v + Kf[:, j, None] * np.where(finite, F[j], 0.0)
        v = v / qp.tau_max
        lb = -1.0 + tf / qp.tau_max
        ub = 1.0 + tf / qp.tau_max
        yn = np.zeros_like(F)
        for j in range(qp.Np):
            yn = yn + qp.Gn[:, j, None] * v[j]
        yn = yn + np.where(finite, F, 0.0) / qp.theta_max
        margin = 1e-9
        inside = (
            np.all(v >= lb + margin, axis=0)
            & np.all(v <= ub - margin, axis=0)
            & np.all(np.abs(yn) <= 1.0 - margin, axis=0)
        )
        need = np.flatnonzero(finite & ~inside)
        if need.size == 0:
            return u
        assert self._qp is not None
        u = u.copy()
        for i in need.tolist():
            self.qp_solves += 1
            try:
                U = self._qp.solve(F[:, i], float(tf[i]))
            except Exception:  # a solver failure is a counted fallback, never a crash
                U = None
            if U is None or not np.all(np.isfinite(U)):
                self.qp_fallbacks[i] += 1
            else:
                u[i] = float(U[0])
        return u


class BatchPIDFF(BatchMPC):
    """:class:`cwstab.controllers.pid_ff.PIDFeedForward` for N rows: the PID law, the MPC design's observer.

    The observer's gate decides; a rejected reading holds the PID's output and state; the command is
    ``guard(CO − τf)``. Needs ``pid.Ts == mpc.Ts`` (the observer is the MPC design's).
    """

    def __init__(self, design: EstimationMPCDesign, pid: PIDSettings, n: int) -> None:
        tau_max = design.tau_max
        self.pid = BatchPID(pid, tau_max, GateParams(math.inf, 0.0, 0, 0, 2**62, 0.0, tau_max), n)
        super().__init__(design, n, constrained=False)
        self.name = "pid_ff"

    def reset(self) -> None:
        """Observer and PID state zeroed, gate cleared."""
        super().reset()
        self.pid.reset()

    def _law(self, y: FloatArray, acc: BoolArray) -> FloatArray:
        return self.pid.step(y, accept=acc)


BatchController = BatchPID | BatchMPC
BATCH_CONTROLLERS = ("pid", "mpc_unconstrained", "mpc_constrained", "pid_ff")
"""The controllers the batched engine runs."""


def make_batch_controller(
    name: str,
    model: RollModel,
    settings: Settings,
    n: int,
    design: EstimationMPCDesign | None = None,
) -> BatchController:
    """The batched controller ``name`` designed on ``model`` with ``settings`` for ``n`` rows."""
    if name == "pid":
        return BatchPID(settings.pid, settings.wing.tau_max_Nm, gate_params(settings, settings.pid.Ts), n)
    if name not in BATCH_CONTROLLERS:
        raise ConfigError(f"controller {name!r}: unknown (expected one of {', '.join(BATCH_CONTROLLERS)})")
    design = design or design_estimation_mpc(model, settings)
    if name == "pid_ff":
        if not math.isclose(settings.pid.Ts, settings.mpc.Ts, rel_tol=0.0, abs_tol=1e-12):
            raise ConfigError("pid_ff: the batched engine needs pid.Ts = mpc.Ts (it runs the MPC design's observer)")
        return BatchPIDFF(design, settings.pid, n)
    return BatchMPC(design, n, constrained=name == "mpc_constrained")


@dataclass(frozen=True, eq=False)
class BatchResult:
    """N closed-loop runs of one controller on one scenario; time-major arrays (n, N) at the controller rate.

    Attributes mirror :class:`cwstab.simulate.closed_loop.SimResult`; the counters are (N,) arrays and
    ``step_ns`` is the wall time of one batched controller step divided by N (amortised per row), ns.
    """

    scenario: str
    controller: str
    Ts: float
    arm_m: float
    tau_max: float
    edges: FloatArray
    t: FloatArray
    theta: FloatArray
    theta_meas: FloatArray
    tip: FloatArray
    tau_cmd: FloatArray
    tau_applied: FloatArray
    tau_w_hat: FloatArray
    step_ns: FloatArray
    qp_fallbacks: IntArray
    rejected_samples: IntArray
    sensor_failures: IntArray
    qp_solves: int
    noise_sigma_rad: float


def simulate_batch(
    controller: BatchController,
    plant: BatchSimplePlant,
    tau_w: BatchTorqueFn,
    duration_s: float,
    sigma_rad: float,
    seeds: IntArray,
    *,
    arm_m: float,
    edges: FloatArray | Sequence[float] = (),
    scenario: str = "",
    full: bool = False,
) -> BatchResult:
    """Run N closed loops from rest for ``duration_s`` (n = round(duration/Ts) + 1 samples).

    Parameters
    ----------
    controller : BatchPID or BatchMPC
        Reset before the run; its rows are the plant's.
    plant : BatchSimplePlant
        Same sample time as the controller.
    tau_w : BatchTorqueFn
        The disturbance, N·m.
    duration_s : float
        Simulated time, s.
    sigma_rad : float
        IMU noise σ, rad.
    seeds : (N,) int array
        Noise seed per row.
    arm_m : float
        Wingtip arm d/2, m.
    edges : array
        Disturbance-change times, s (for the settling metrics).
    scenario : str
        Name recorded in the result.
    full : bool
        Also record the measured θ and the wind estimates (otherwise they are empty (0, N) arrays).
    """
    Ts = controller.Ts
    if abs(plant.Ts - Ts) > 1e-12 * Ts:
        raise ConfigError(f"plant Ts {plant.Ts} differs from the controller {controller.name!r} Ts {Ts}")
    if controller.n != plant.n:
        raise ConfigError(f"controller has {controller.n} rows, plant {plant.n}")
    n = round(duration_s / Ts) + 1
    N = plant.n
    controller.reset()
    theta = np.empty((n, N))
    meas = np.empty((n if full else 0, N))
    cmd = np.empty((n, N))
    applied = np.empty((n, N))
    what = np.empty((n if full else 0, N))
    step_ns = np.empty(n)
    clock = time.perf_counter_ns
    with np.errstate(invalid="ignore", over="ignore"):
        y = plant.reset(tau_w, n, sigma_rad, seeds)
        for k in range(n):
            theta[k] = plant.theta
            if full:
                meas[k] = y
            c0 = clock()
            u = controller.step(y)
            step_ns[k] = (clock() - c0) / max(N, 1)
            cmd[k] = u
            if full:
                what[k] = controller.tau_w_hat
            y = plant.advance(u)
            applied[k] = plant.applied
    ed = np.asarray(edges, dtype=float)
    return BatchResult(
        scenario=scenario,
        controller=controller.name,
        Ts=Ts,
        arm_m=arm_m,
        tau_max=plant.tau_max,
        edges=ed[(ed >= 0.0) & (ed < duration_s)],
        t=np.arange(n, dtype=float) * Ts,
        theta=theta,
        theta_meas=meas,
        tip=theta * arm_m,
        tau_cmd=cmd,
        tau_applied=applied,
        tau_w_hat=what,
        step_ns=step_ns,
        qp_fallbacks=controller.qp_fallbacks.copy(),
        rejected_samples=controller.rejected.copy(),
        sensor_failures=controller.failures.copy(),
        qp_solves=int(controller.qp_solves),
        noise_sigma_rad=float(sigma_rad),
    )


def run_batch(
    name: str,
    model: RollModel,
    settings: Settings,
    plants: PlantBatch,
    scenario: Scenario,
    seeds: IntArray,
    tau_w: BatchTorqueFn | None = None,
    design: EstimationMPCDesign | None = None,
    full: bool = False,
) -> BatchResult:
    """Controller ``name`` designed on ``model`` against ``plants`` under ``scenario``, one noise seed per row.

    ``settings`` gives τmax, the arm, the substeps and the IMU σ (``noise.imu_sigma_deg``); ``tau_w``
    replaces the scenario's disturbance (e.g. per-row turbulence).
    """
    ctrl = make_batch_controller(name, model, settings, plants.n, design)
    plant = BatchSimplePlant(plants, ctrl.Ts, settings.wing.tau_max_Nm, settings.sim.substeps)

    shared = SharedTorque(scenario, settings, ctrl.Ts / settings.sim.substeps)
    return simulate_batch(
        ctrl,
        plant,
        tau_w or shared,
        scenario.duration_s,
        float(np.deg2rad(settings.noise.imu_sigma_deg)),
        seeds,
        arm_m=settings.wing.arm_m,
        edges=scenario.edges(),
        scenario=scenario.name,
        full=full,
    )


class SharedTorque:
    """A scenario's τw(t) for every row (a :data:`BatchTorqueFn`).

    ``constant_on_pieces`` is True when τw is piecewise constant with every change on the plant's piece grid
    (weight or torque steps, held wind speeds at multiples of Ts/substeps: all built-in steps), which lets the
    plant skip the per-row evaluation of its split pieces (their value is the grid piece's, exactly).
    """

    per_row = False

    def __init__(self, scenario: Scenario, settings: Settings, piece_s: float) -> None:
        from cwstab.simulate.scenarios import TorqueSteps, WeightSteps, WindSpeed

        self.scenario = scenario
        self.settings = settings
        d = scenario.disturbance
        held = False
        if isinstance(d, WeightSteps | TorqueSteps) or (isinstance(d, WindSpeed) and d.interpolation == "step"):
            x = np.asarray(d.times_s, dtype=float) / piece_s
            held = bool(np.all(np.abs(x - np.round(x)) <= 1e-9 * np.maximum(1.0, np.abs(x))))
        self.constant_on_pieces = held

    def __call__(self, t: FloatArray) -> FloatArray:
        """τw (N·m) at times t (s), any shape."""
        return self.scenario.tau_w(t, self.settings)
