"""The N plants of the batched engine: their parameters, their exact ZOH and the simple plant advanced as arrays.

:class:`PlantBatch` holds N plants' J, K, B, Td; :class:`BatchSimplePlant` is N copies of
:class:`cwstab.simulate.plant.SimplePlant` (exact ZOH per plant, the fractional delay's piece split as there,
the disturbance sampled at the pieces' midpoints), advanced one sample at a time with element-wise
arithmetic in the scalar plant's order; :func:`noise_batch` draws each row's IMU noise from its own seed.
Re-exported by :mod:`cwstab.simulate.batch` (the engine's docstring states the rules these follow).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.validate import BoolArray, FloatArray, IntArray, check_int, check_scalar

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
    def rate(self) -> FloatArray:
        """True roll rates now, rad/s."""
        return self._om

    @property
    def applied(self) -> FloatArray:
        """Torques applied at the start of the last interval, N·m."""
        return self._applied
