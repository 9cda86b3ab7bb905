"""The configured IMU channels, measured from the true motion of a run (``[sensors]``, docs/simulation.md).

Each channel (``imu0.angle``, ``imu0.rate``, ``imu1.angle`` ...) is sampled at its IMU's rate, a multiple
``ratio`` of the control rate, at ``t_j = j·Ts/ratio``. The sample at ``t_j`` is

* the true roll angle / roll rate at ``t_j − latency`` (0 before t = 0: the wing starts at rest),
* plus, for the rate, the gyro bias ``b_j = b + w·√dt·(z_0 + … + z_{j−1})`` (constant + random walk),
* plus white noise of the channel's σ (per sample),
* rounded to the quantisation step (0 = none).

Between control samples the true motion is the cubic Hermite interpolant of the exact (θ, θ') at the two
neighbouring control samples (the rate: its derivative); at a control sample it is the exact state.

Random streams: ``imu0.angle`` draws from ``numpy.random.default_rng(seed)`` — the stream of today's
single angle IMU, so the default configuration's noise is bit-identical — and every other channel from
its own ``default_rng([seed, 1 + imu, c])`` (c = 0 angle, 1 rate noise, 2 bias walk).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cwstab.config.sensors import ResolvedImu
from cwstab.validate import FloatArray

UNITS = {"angle": "rad", "rate": "rad/s"}
"""Unit of each channel kind."""


@dataclass(frozen=True, eq=False)
class SensorChannel:
    """One time-stamped channel of a run: ``value[j]`` measured at ``t[j]`` (s), in ``unit``."""

    t: FloatArray
    value: FloatArray
    unit: str


def hermite(xq: FloatArray, Ts: float, theta: FloatArray, rate: FloatArray) -> tuple[FloatArray, FloatArray]:
    """True (θ, θ') at ``xq`` control periods (t = xq·Ts) from the states at the samples ``k·Ts`` (rad, rad/s).

    Cubic Hermite between neighbouring samples (exact at the samples); 0 before t = 0 (rest).
    """
    n = theta.shape[0]
    xq = np.asarray(xq, dtype=float)
    if n == 1:
        zero = np.zeros_like(xq)
        return np.where(xq >= 0, theta[0], zero), np.where(xq >= 0, rate[0], zero)
    x = np.maximum(xq, 0.0)
    i = np.clip(np.floor(x).astype(int), 0, n - 2)
    s = x - i
    s2, s3 = s * s, s * s * s
    th = (
        (2 * s3 - 3 * s2 + 1) * theta[i]
        + (s3 - 2 * s2 + s) * Ts * rate[i]
        + (-2 * s3 + 3 * s2) * theta[i + 1]
        + (s3 - s2) * Ts * rate[i + 1]
    )
    dth = (
        (6 * s2 - 6 * s) * theta[i]
        + (3 * s2 - 4 * s + 1) * Ts * rate[i]
        + (-6 * s2 + 6 * s) * theta[i + 1]
        + (3 * s2 - 2 * s) * Ts * rate[i + 1]
    ) / Ts
    dth = np.where(s == 0.0, rate[i], np.where(s == 1.0, rate[i + 1], dth))
    before = xq < 0.0
    return np.where(before, 0.0, th), np.where(before, 0.0, dth)


def control_imu(imus: tuple[ResolvedImu, ...]) -> ResolvedImu:
    """The IMU whose angle the controllers read: the first with an angle channel (the config ensures one)."""
    return next(m for m in imus if "angle" in m.channels)


class SensorSuite:
    """The noise, bias and time grid of every configured channel of one run of ``n`` control samples.

    Parameters
    ----------
    imus : tuple of ResolvedImu
        :func:`cwstab.config.sensors.resolved_imus`.
    seed : int
        ``[noise] seed``.
    Ts : float
        Control sample time, s.
    n : int
        Control samples of the run.
    """

    def __init__(self, imus: tuple[ResolvedImu, ...], seed: int, Ts: float, n: int) -> None:
        self.imus = imus
        self.Ts = Ts
        self.n = n
        self._t: dict[int, FloatArray] = {}
        self._add: dict[str, FloatArray] = {}
        for m in imus:
            N = (n - 1) * m.ratio + 1
            self._t[m.index] = np.arange(N, dtype=float) * (Ts / m.ratio)
            for c in m.channels:
                name = f"{m.prefix}.{c}"
                if c == "angle":
                    self._add[name] = angle_stream(m, seed, N)
                else:
                    white = m.rate_sigma * np.random.default_rng([seed, 1 + m.index, 1]).standard_normal(N)
                    bias = np.full(N, m.rate_bias)
                    if m.bias_walk > 0.0:
                        z = np.random.default_rng([seed, 1 + m.index, 2]).standard_normal(N)
                        steps = m.bias_walk * math.sqrt(Ts / m.ratio) * z[:-1]
                        bias = bias + np.concatenate(([0.0], np.cumsum(steps)))
                    self._add[name] = bias + white
        self.control_imu = control_imu(imus)
        """The IMU whose angle the controllers read (the first with an angle channel)."""

    @property
    def names(self) -> tuple[str, ...]:
        """The channel names, ``imu0.angle`` ...."""
        return tuple(self._add)

    def _measure(self, m: ResolvedImu, kind: str, j: FloatArray, theta: FloatArray, rate: FloatArray) -> FloatArray:
        """Samples ``j`` (indices as floats) of channel ``kind`` of IMU ``m``."""
        return _sample(m, kind, self.Ts, j, theta, rate, self._add[f"{m.prefix}.{kind}"][j.astype(int)])

    def control_angle(self, k: int, theta: FloatArray, rate: FloatArray) -> float:
        """The controllers' angle reading at control sample k, rad (``theta``, ``rate``: the states up to k)."""
        m = self.control_imu
        j = np.array([float(k * m.ratio)])
        return float(self._measure(m, "angle", j, theta[: k + 1], rate[: k + 1])[0])

    def block(self, k: int, names: tuple[str, ...], theta: FloatArray, rate: FloatArray) -> FloatArray:
        """The samples of channels ``names`` in ``(t_{k−1}, t_k]``, ``(ratio, len(names))`` (rad, rad/s).

        Every named channel's IMU samples ``ratio`` times per control period (one rate; the IMU estimator's
        design checks it); the last row is at t_k; rows before t = 0 are NaN. ``theta``, ``rate``: the states up
        to k.
        """
        by_name = {f"{m.prefix}.{c}": (m, c) for m in self.imus for c in m.channels}
        r = by_name[names[0]][0].ratio
        j = np.arange((k - 1) * r + 1, k * r + 1, dtype=float)
        ok = j >= 0
        out = np.full((r, len(names)), np.nan)
        for col, name in enumerate(names):
            m, c = by_name[name]
            out[ok, col] = self._measure(m, c, j[ok], theta[: k + 1], rate[: k + 1])
        return out

    def channels(self, theta: FloatArray, rate: FloatArray) -> dict[str, SensorChannel]:
        """Every channel over the whole run from the true states at the control samples (rad, rad/s)."""
        out = {}
        for m in self.imus:
            for c in m.channels:
                j = np.arange(self._t[m.index].size, dtype=float)
                v = self._measure(m, c, j, theta, rate)
                out[f"{m.prefix}.{c}"] = SensorChannel(self._t[m.index], v, UNITS[c])
        return out


def _sample(
    m: ResolvedImu, kind: str, Ts: float, j: FloatArray, theta: FloatArray, rate: FloatArray, add: FloatArray
) -> FloatArray:
    """Samples ``j`` of channel ``kind``: the true motion at ``t_j − latency`` + ``add`` (noise, bias), quantised.

    ``theta``, ``rate``: (k,) or (k, rows) states at the control samples (one arithmetic for a run and a batch).
    """
    th, om = hermite(j / m.ratio - m.latency_s / Ts, Ts, theta, rate)
    v = (th if kind == "angle" else om) + add
    q = m.angle_quant if kind == "angle" else m.rate_quant
    return np.asarray(q * np.round(v / q) if q > 0.0 else v, dtype=float)


def angle_stream(m: ResolvedImu, seed: int, N: int) -> FloatArray:
    """The white noise of IMU ``m``'s angle channel, ``N`` samples, rad (the stream of :class:`SensorSuite`)."""
    rng = np.random.default_rng(seed if m.index == 0 else [seed, 1 + m.index, 0])
    return np.asarray(m.angle_sigma * rng.standard_normal(N), dtype=float)


class BatchAngle:
    """The controllers' angle of ``rows`` runs at once (the batched engine): row i is what
    :meth:`SensorSuite.control_angle` gives with ``seeds[i]``, bit for bit.

    Parameters
    ----------
    imu : ResolvedImu
        The IMU the controllers read (the first with an angle channel).
    seeds : (rows,) int array
        ``[noise] seed`` per row.
    Ts : float
        Control sample time, s.
    n : int
        Control samples of the run.
    """

    def __init__(self, imu: ResolvedImu, seeds: NDArray[np.int64], Ts: float, n: int) -> None:
        self.imu = imu
        self.Ts = Ts
        N = (n - 1) * imu.ratio + 1
        self._add = np.stack([angle_stream(imu, int(s), N)[:: imu.ratio] for s in seeds.tolist()], axis=1)

    def read(self, k: int, theta: FloatArray, rate: FloatArray) -> FloatArray:
        """The angles at control sample k, (rows,) rad (``theta``, ``rate``: (≥ k+1, rows) states up to k)."""
        m = self.imu
        j = np.array([float(k * m.ratio)])
        v = _sample(m, "angle", self.Ts, j, theta[: k + 1], rate[: k + 1], self._add[k])
        return np.asarray(v.reshape(-1), dtype=float)


def is_plain(imus: tuple[ResolvedImu, ...], sigma_rad: float) -> bool:
    """Whether ``imus`` is today's single angle IMU (control rate, no latency or quantisation, σ = ``sigma_rad``)."""
    if len(imus) != 1:
        return False
    m = imus[0]
    return (
        m.channels == ("angle",)
        and m.ratio == 1
        and m.latency_s == 0.0
        and m.angle_quant == 0.0
        and m.angle_sigma == sigma_rad
    )
