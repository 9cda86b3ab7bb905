"""Dryden crosswind turbulence on top of a mean wind: the ``turbulence`` scenario kind.

The lateral (crosswind) gust velocity is the Dryden form of MIL-F-8785C (§3.7.2.2; the same spectrum
MIL-HDBK-1797 writes with ``2 L_v``)::

    Φ_v(Ω) = σ_v² (L_v/π) (1 + 3 L_v² Ω²) / (1 + L_v² Ω²)²        (Ω spatial frequency, rad/m, one-sided)

frozen and advected past the wing at speed V (Taylor's hypothesis), so in time it is the output of

    H_v(s) = σ_v √(T) (1 + √3 T s) / (1 + T s)²,     T = L_v / V,

driven by unit-intensity white noise (its variance is exactly σ_v²). Low-altitude defaults (MIL-F-8785C,
h in ft): ``L_v = h / (0.177 + 0.000823 h)^1.2`` and ``σ_v = 0.1 W20 / (0.177 + 0.000823 h)^0.4``, with
W20 taken as the mean wind. The wind speed is ``v(t) = mean + v_g(t)`` from ``start_s`` on (0 before) and the
torque goes through the wind-torque model of :mod:`cwstab.simulate.scenarios`, τw = c·v·|v|.

Realisation: the filter's state is sampled exactly on a grid of ``dt_s`` (``x(k+1) = e^{A dt} x(k) + w(k)``,
``w ~ N(0, Q_d)`` with Q_d from Van Loan's method; x(0) from the stationary covariance, so the gusts are
stationary from t = 0), and v_g is linearly interpolated between the grid points. The noise comes from
``numpy.random.default_rng(seed)``; the single run and the batched engine share :func:`gust_realisations`, so
a sample's turbulence is the same in ``cwstab sweep`` and in ``cwstab compare`` with the same seed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from cwstab.errors import ConfigError
from cwstab.ranges import check_run_samples
from cwstab.units import KMH_MS
from cwstab.validate import FloatArray, check_int, check_scalar

if TYPE_CHECKING:
    from cwstab.config import Settings

DEFAULT_TURBULENCE: dict[str, Any] = {
    "kind": "turbulence",
    "duration_s": 60.0,
    "mean_kmh": 8.0,
    "start_s": 10.0,
    "height_m": 10.0,
    "description": "8 km/h crosswind from t = 10 s with Dryden turbulence (MIL-F-8785C low altitude, h = 10 m)",
}
"""The sweep's ``turbulence`` scenario unless the config defines ``[scenarios.turbulence]``."""

FT_M = 0.3048
"""One foot, m."""
MAX_SPEED_KMH = 1000.0
"""Largest |mean wind| and advection speed, km/h (as ``wind.ref_speed_kmh``)."""
MAX_LENGTH_M = 1e4
"""Largest scale length L_v, m (MIL-F-8785C's largest is 1750 ft = 533 m); beyond, the gust filter's
stationary covariance is too ill-conditioned to factor (L_v = 1e6 m fails, 1e308 overflows)."""
MAX_TIME_CONSTANT_S = 1e4
"""Largest T = L_v/V, s: the same conditioning limit, for a slow advection."""
KEYS = {"mean_kmh", "sigma_kmh", "length_m", "height_m", "airspeed_kmh", "start_s", "dt_s", "seed"}
REQUIRED = {"mean_kmh"}


def low_altitude_length_m(height_m: float) -> float:
    """MIL-F-8785C low-altitude lateral scale length L_v (m) at height ``height_m`` (m, 10 ft ≤ h < 1000 ft)."""
    h = max(height_m / FT_M, 10.0)
    return float(h / (0.177 + 0.000823 * h) ** 1.2 * FT_M)


def low_altitude_sigma(height_m: float, w20: float) -> float:
    """MIL-F-8785C low-altitude lateral intensity σ_v for the wind speed ``w20`` at 20 ft (same unit)."""
    h = max(height_m / FT_M, 10.0)
    return float(0.1 * abs(w20) / (0.177 + 0.000823 * h) ** 0.4)


def dryden_state_space(sigma: float, length: float, speed: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A, B, C)`` of H_v(s) = σ√T (1 + √3 T s)/(1 + T s)², T = length/speed (units of σ per √s)."""
    T = length / speed
    A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
    B = np.array([0.0, 1.0])
    C = sigma * math.sqrt(T) / T**2 * np.array([1.0, math.sqrt(3.0) * T])
    return A, B, C


def discretise(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Ad, chol(Qd), chol(P∞))``: exact sampling of x' = A x + B η (Van Loan), stationary covariance."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = np.outer(B, B)
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    Qd = 0.5 * (Qd + Qd.T)
    P = scipy.linalg.solve_continuous_lyapunov(A, -np.outer(B, B))
    P = 0.5 * (P + P.T)
    return Ad, np.linalg.cholesky(Qd), np.linalg.cholesky(P)


def gust_realisations(dist: Turbulence, seeds: Sequence[int], n_grid: int) -> FloatArray:
    """Gust velocities v_g (m/s) on the grid ``k·dt`` for each seed: (n_grid, len(seeds)), column per seed."""
    check_run_samples("turbulence grid", n_grid, dist.dt_s, len(seeds))  # before (n_grid, 2, N) is allocated
    A, B, C = dryden_state_space(dist.sigma_kmh * KMH_MS, dist.length_m, dist.advection_ms)
    Ad, Lq, Lp = discretise(A, B, dist.dt_s)
    N = len(seeds)
    w = np.empty((n_grid, 2, N))
    x0 = np.empty((2, N))
    for i, s in enumerate(seeds):
        rng = np.random.default_rng(int(s))
        x0[:, i] = Lp @ rng.standard_normal(2)
        w[:, :, i] = rng.standard_normal((n_grid, 2)) @ Lq.T
    out = np.empty((n_grid, N))
    x0_, x1_ = x0[0].copy(), x0[1].copy()
    for k in range(n_grid):
        out[k] = C[0] * x0_ + C[1] * x1_
        x0_, x1_ = Ad[0, 0] * x0_ + Ad[0, 1] * x1_ + w[k, 0], Ad[1, 0] * x0_ + Ad[1, 1] * x1_ + w[k, 1]
    return out


def _interp(t: FloatArray, dt: float, grid: FloatArray) -> FloatArray:
    """Linear interpolation of ``grid`` (n_grid, N) at times ``t`` (…, N) (row-wise per column), t >= 0."""
    x = np.maximum(t, 0.0) / dt
    i = np.minimum(np.floor(x).astype(np.int64), grid.shape[0] - 2)
    f = x - i
    cols = np.arange(grid.shape[1])
    lo = grid[i, cols]
    hi = grid[i + 1, cols]
    return np.asarray(lo + f * (hi - lo), dtype=float)


@dataclass(frozen=True, eq=False)
class Turbulence:
    """Mean crosswind plus Dryden lateral turbulence (see the module docstring); τw = c·v|v|.

    Attributes
    ----------
    mean_kmh, sigma_kmh : float
        Mean wind and gust intensity σ_v, km/h.
    length_m : float
        Scale length L_v, m.
    airspeed_kmh : float
        Speed at which the frozen turbulence passes the wing, km/h (V in T = L_v/V).
    start_s : float
        The wind (mean and gusts) acts from this time on, s; it is the scenario's one edge.
    dt_s : float
        Grid of the realisation, s.
    seed : int
        Seed of the realisation.
    """

    mean_kmh: float
    sigma_kmh: float
    length_m: float
    airspeed_kmh: float
    start_s: float = 10.0
    dt_s: float = 0.01
    seed: int = 0
    kind = "turbulence"
    _cache: dict[int, FloatArray] = field(default_factory=dict, repr=False)

    @property
    def advection_ms(self) -> float:
        """V, m/s."""
        return self.airspeed_kmh * KMH_MS

    def with_seed(self, seed: int) -> Turbulence:
        """The same turbulence with another realisation."""
        return replace(self, seed=int(seed), _cache={})

    def _grid(self, t_max: float) -> FloatArray:
        n = math.ceil(max(t_max, 0.0) / self.dt_s) + 2
        n = 1 << max(6, (n - 1).bit_length())  # cache by power of two; a longer draw extends a shorter one
        if n not in self._cache:
            self._cache[n] = gust_realisations(self, [self.seed], n)
        return self._cache[n]

    def speed(self, t: FloatArray) -> FloatArray:
        """Wind speed v(t), m/s (0 before ``start_s``)."""
        t = np.asarray(t, dtype=float)
        grid = self._grid(float(np.max(t)) if t.size else 0.0)
        vg = _interp(t.reshape(-1, 1), self.dt_s, grid).reshape(t.shape)
        v = self.mean_kmh * KMH_MS + vg
        return np.asarray(np.where(t >= self.start_s, v, 0.0), dtype=float)

    def torque(self, t: FloatArray, settings: Settings) -> FloatArray:
        """τw(t), N·m."""
        v = self.speed(t)
        c = settings.wind.coefficient(settings.wing.arm_m)
        return np.asarray(c * v * np.abs(v), dtype=float)

    def edges(self) -> FloatArray:
        """The wind onset, s."""
        return np.array([self.start_s])


class BatchTurbulence:
    """Per-row turbulence for the batched engine: column i is ``dist.with_seed(seeds[i])``.

    A :data:`cwstab.simulate.batch.BatchTorqueFn` with ``per_row = True``.
    """

    per_row = True

    def __init__(self, dist: Turbulence, seeds: Sequence[int], settings: Settings, t_max: float) -> None:
        self.dist = dist
        self.c = settings.wind.coefficient(settings.wing.arm_m)
        n = math.ceil(max(t_max, 0.0) / dist.dt_s) + 2
        n = 1 << max(6, (n - 1).bit_length())
        self.grid = gust_realisations(dist, [int(s) for s in seeds], n)
        self.N = len(seeds)

    def __call__(self, t: FloatArray) -> FloatArray:
        """τw (n, N) for times (n,) or (n, N), N·m."""
        t = np.asarray(t, dtype=float)
        if t.ndim == 1:
            t = np.broadcast_to(t[:, None], (t.size, self.N))
        vg = _interp(t, self.dist.dt_s, self.grid)
        d = self.dist
        v = np.where(t >= d.start_s, d.mean_kmh * KMH_MS + vg, 0.0)
        return np.asarray(self.c * v * np.abs(v), dtype=float)


def turbulence_from_table(prefix: str, table: Mapping[str, Any]) -> Turbulence:
    """A :class:`Turbulence` from a ``[scenarios.NAME]`` table of kind ``turbulence`` (errors name the key)."""
    mean = check_scalar(f"{prefix}.mean_kmh", table["mean_kmh"], low=-MAX_SPEED_KMH, high=MAX_SPEED_KMH)
    height = check_scalar(f"{prefix}.height_m", table.get("height_m", 10.0), low=0.0, low_open=True, high=300.0)
    sigma = check_scalar(
        f"{prefix}.sigma_kmh", table.get("sigma_kmh", low_altitude_sigma(height, mean)), low=0.0, high=200.0
    )
    length = check_scalar(
        f"{prefix}.length_m",
        table.get("length_m", low_altitude_length_m(height)),
        low=0.0,
        low_open=True,
        high=MAX_LENGTH_M,
    )
    air = check_scalar(
        f"{prefix}.airspeed_kmh",
        table.get("airspeed_kmh", max(abs(mean), 3.6)),
        low=0.0,
        low_open=True,
        high=MAX_SPEED_KMH,
    )
    if length / (air * KMH_MS) > MAX_TIME_CONSTANT_S:
        raise ConfigError(
            f"{prefix}.length_m: expected L_v/V <= {MAX_TIME_CONSTANT_S:g} s (V = airspeed_kmh), "
            f"got {length / (air * KMH_MS):.3g} s; raise airspeed_kmh or shorten length_m"
        )
    dt = check_scalar(f"{prefix}.dt_s", table.get("dt_s", 0.01), low=1e-4, high=1.0)
    if length / (air * KMH_MS) < 2.0 * dt:
        raise ConfigError(f"{prefix}.dt_s: expected at most half of L_v/V = {length / (air * KMH_MS):.3g} s")
    return Turbulence(
        mean_kmh=mean,
        sigma_kmh=sigma,
        length_m=length,
        airspeed_kmh=air,
        start_s=check_scalar(f"{prefix}.start_s", table.get("start_s", 10.0), low=0.0),
        dt_s=dt,
        seed=check_int(f"{prefix}.seed", table.get("seed", 0), low=0, high=2**53),
    )
