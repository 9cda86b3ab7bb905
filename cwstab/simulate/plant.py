"""The simplified plant: continuous roll dynamics with the true input delay, saturation and IMU noise.

``J θ'' = −K θ − B θ' + sat(τm(t − Td)) + τw(t)`` is integrated *exactly* between controller
samples. The controller's command τm(k) is held over one sample and reaches the plant Td later:
with ``Td = kd·Ts + f`` (``0 <= f < Ts``) the command of sample k − kd − 1 acts during the first
f seconds of the interval [t_k, t_k + Ts) and the one of sample k − kd during the rest, so a
fractional delay is applied exactly. The interval is cut into ``substeps`` equal sub-steps,
the one containing the switch at f split in two; the disturbance is held at each piece's
midpoint value; each piece is an exact ZOH step ``x ← e^{Ah} x + Γ(h) (τm + τw)``. All pieces
are composed once, at construction, into ``x(k+1) = Φ x(k) + b_old τm(k−kd−1) + b_new τm(k−kd)
+ M w(k)`` where w(k) holds the disturbance samples of the interval, so a sample costs a few
scalar operations.

Every plant follows the :class:`Plant` protocol used by :func:`cwstab.simulate.closed_loop.simulate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from cwstab.errors import ConfigError
from cwstab.model import RollModel, zoh
from cwstab.validate import FloatArray, check_int, check_scalar

TorqueFn = Callable[[FloatArray], FloatArray]
"""Vectorised disturbance τw(t): array of times (s) → array of torques (N·m)."""


class Plant(Protocol):
    """A simulated wing sampled at the controller's rate.

    ``reset`` starts a run (state at rest, disturbance and noise prepared for ``n_samples``
    intervals) and returns the measured θ at t = 0; ``advance`` applies one command, moves
    the plant by one sample time and returns the measured θ at the next sample.
    """

    name: str
    """``"simple"`` or ``"motors"``."""
    Ts: float
    """Sample time, s."""

    def reset(self, tau_w: TorqueFn, n_samples: int) -> float:
        """Start a run of ``n_samples`` intervals under disturbance ``tau_w``; measured θ(0), rad."""

    def advance(self, tau_cmd: float) -> float:
        """Send command ``tau_cmd`` (N·m) at the current sample; return the measured θ one sample later."""

    @property
    def theta(self) -> float:
        """True roll angle at the current sample, rad."""

    @property
    def applied(self) -> float:
        """Torque the actuators applied at the start of the last interval advanced, N·m."""


def split_interval(Ts: float, substeps: int, switch: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Piece boundaries of one sample interval: ``substeps`` equal pieces, cut also at ``switch``.

    Parameters
    ----------
    Ts : float
        Interval length, s.
    substeps : int
        Number of equal sub-steps.
    switch : float
        Time in [0, Ts) at which the delayed command changes (0 = on the sample).

    Returns
    -------
    lengths : (m,) array
        Piece lengths, s (sum Ts).
    before : (m,) bool array
        True for the pieces that lie before ``switch`` (they see the older command).
    """
    grid = np.linspace(0.0, Ts, substeps + 1)
    if switch > 0.0 and np.min(np.abs(grid - switch)) > 1e-9 * Ts:
        grid = np.sort(np.r_[grid, switch])
    lengths = np.diff(grid)
    before = grid[1:] <= switch + 1e-12 * Ts
    return lengths, before


def delay_split(Td: float, Ts: float) -> tuple[int, float]:
    """``(kd, f)`` with ``Td = kd·Ts + f``, ``0 <= f < Ts`` (f snapped to 0 within 1e-9·Ts)."""
    kd = math.floor(Td / Ts + 1e-9)
    frac = Td - kd * Ts
    if frac < 1e-9 * Ts:
        frac = 0.0
    return kd, frac


class ImuNoise:
    """Seeded white noise on the measured roll angle (a fresh, identical draw at every reset).

    Parameters
    ----------
    sigma_rad : float
        Standard deviation, rad (0 = noiseless).
    seed : int
        Seed of the numpy Generator.
    """

    def __init__(self, sigma_rad: float, seed: int) -> None:
        self.sigma = check_scalar("noise.imu_sigma", sigma_rad, low=0.0)
        self.seed = check_int("noise.seed", seed, low=0)

    def draw(self, n: int) -> FloatArray:
        """``n`` noise samples, rad."""
        if self.sigma == 0.0:
            return np.zeros(n)
        rng = np.random.default_rng(self.seed)
        return np.asarray(self.sigma * rng.standard_normal(n), dtype=float)


class SimplePlant:
    """The roll model with exact (fractional) input delay, saturation ±τmax and IMU noise.

    Parameters
    ----------
    model : RollModel
        The *plant's* J, K, B, Td (may differ from the controller's design model).
    Ts : float
        Controller sample time, s.
    tau_max : float
        Actuator limit, N·m; commands are clipped to ±tau_max.
    noise : ImuNoise
        Measurement noise.
    substeps : int
        Sub-steps per sample at which the disturbance is sampled (midpoint rule).

    A model with a motor lag ``Tm > 0`` adds the state τa (``Tm τa' = sat(τm(t − Td)) − τa``, the torque
    that acts on the wing), composed exactly like the rest; ``Tm = 0`` is the plant without it.
    """

    name = "simple"

    def __init__(self, model: RollModel, Ts: float, tau_max: float, noise: ImuNoise, substeps: int = 20) -> None:
        self.model = model
        self.Ts = check_scalar("Ts", Ts, low=0.0, low_open=True, error=ConfigError)
        self.tau_max = check_scalar("wing.tau_max_Nm", tau_max, low=0.0, low_open=True)
        self.noise = noise
        self.kd, self.frac = delay_split(model.delay, self.Ts)
        lengths, before = split_interval(self.Ts, check_int("sim.substeps", substeps, low=1), self.frac)
        self.mid = np.cumsum(lengths) - 0.5 * lengths
        self._lag = model.Tm > 0.0
        if self._lag:
            self._compose_lag(lengths, before)
        A, Bc, _ = model.continuous()
        cache: dict[float, tuple[FloatArray, FloatArray]] = {}
        M = np.zeros((2, lengths.size))
        Phi = np.eye(2)
        for i in range(lengths.size - 1, -1, -1):  # Φ_after(i) · Γ_i, from the last piece back
            key = round(float(lengths[i]), 15)
            if key not in cache:
                cache[key] = zoh(A, Bc, float(lengths[i]))
            Ei, Gi = cache[key]
            M[:, i] = Phi @ Gi
            Phi = Phi @ Ei
        self.Phi = Phi
        self.M = M
        self._b_old = M @ before.astype(float)
        self._b_new = M @ np.logical_not(before).astype(float)
        self._W = np.zeros((0, 2))
        self._noise = np.zeros(1)
        self._cmds: list[float] = []
        self._x = (0.0, 0.0)
        self._k = 0
        self._applied = 0.0

    def _compose_lag(self, lengths: FloatArray, before: NDArray[np.bool_]) -> None:
        """The interval map of (θ, θ', τa) with the motor lag: Φ3, command taps and disturbance columns."""
        m = self.model
        A3 = np.array([[0.0, 1.0, 0.0], [-m.K / m.J, -m.B / m.J, 1.0 / m.J], [0.0, 0.0, -1.0 / m.Tm]])
        Phi, M_u, M_w = np.eye(3), np.zeros((3, lengths.size)), np.zeros((3, lengths.size))
        for i in range(lengths.size - 1, -1, -1):
            Ei, Gu = zoh(A3, np.array([0.0, 0.0, 1.0 / m.Tm]), float(lengths[i]))
            Gw = zoh(A3, np.array([0.0, 1.0 / m.J, 0.0]), float(lengths[i]))[1]
            M_u[:, i], M_w[:, i] = Phi @ Gu, Phi @ Gw
            Phi = Phi @ Ei
        self._Phi3, self._M3 = Phi, M_w
        self._b3_old = M_u @ before.astype(float)
        self._b3_new = M_u @ np.logical_not(before).astype(float)
        self._x3 = np.zeros(3)

    def reset(self, tau_w: TorqueFn, n_samples: int) -> float:
        """Rest state, no past commands; disturbance sampled for ``n_samples`` intervals; measured θ(0)."""
        n = check_int("n_samples", n_samples, low=1)
        t_mid = (np.arange(n)[:, None] * self.Ts + self.mid[None, :]).ravel()
        w = np.asarray(tau_w(t_mid), dtype=float).reshape(n, self.mid.size)
        if self._lag:
            self._W3 = w @ self._M3.T
            self._x3 = np.zeros(3)
        self._W = w @ self.M.T
        self._noise = self.noise.draw(n + 1)
        self._cmds = []
        self._x = (0.0, 0.0)
        self._k = 0
        self._applied = 0.0
        return float(self._noise[0])

    def _delayed(self, j: int) -> float:
        return self._cmds[j] if j >= 0 else 0.0

    def advance(self, tau_cmd: float) -> float:
        """One sample with command ``tau_cmd`` (N·m, clipped to ±τmax); measured θ at the next sample, rad."""
        k = self._k
        tm = self.tau_max
        self._cmds.append(min(max(float(tau_cmd), -tm), tm))
        new = self._delayed(k - self.kd)
        old = self._delayed(k - self.kd - 1)
        self._applied = old if self.frac > 0.0 else new
        if self._lag:
            self._applied = float(self._x3[2])  # the lagged torque acting at the start of the interval
            self._x3 = self._Phi3 @ self._x3 + self._W3[k] + self._b3_old * old + self._b3_new * new
            self._x = (float(self._x3[0]), float(self._x3[1]))
            self._k = k + 1
            return self._x[0] + float(self._noise[k + 1])
        th, om = self._x
        P, w, bo, bn = self.Phi, self._W[k], self._b_old, self._b_new
        th2 = P[0, 0] * th + P[0, 1] * om + w[0] + bo[0] * old + bn[0] * new
        om2 = P[1, 0] * th + P[1, 1] * om + w[1] + bo[1] * old + bn[1] * new
        self._x = (float(th2), float(om2))
        self._k = k + 1
        return self._x[0] + float(self._noise[k + 1])

    @property
    def theta(self) -> float:
        """True roll angle now, rad."""
        return self._x[0]

    @property
    def rate(self) -> float:
        """True roll rate now, rad/s."""
        return self._x[1]

    @property
    def applied(self) -> float:
        """Torque applied at the start of the last interval, N·m."""
        return self._applied
