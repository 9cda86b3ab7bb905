"""Measured channels for the causal limit, lifted to the control rate, and their exact sampled responses.

A :class:`Channel` is one IMU channel: the roll ``angle`` (rad) or the gyro's roll ``rate`` θ' (rad/s), sampled
``ratio`` times per control period Ts, with white noise of σ per sample and a latency. At the control rate it
is *lifted* into ``ratio`` control-rate channels: the j-th (j = 0 … ratio−1) is, at control sample k, the sample
taken at ``t_k − j·Ts/ratio``, reporting the motion at ``t_k − j·Ts/ratio − latency`` (the wing is at rest
before t = 0). Every lifted channel has its own white noise of the channel's σ.

:func:`channel_samples` computes a lifted channel's noise-free value at every control sample, for the wind of
a scenario alone or for one 1 N·m command pulse, *exactly* from the plant of
:class:`~cwstab.simulate.plant.SimplePlant`: the same interval pieces (``sim.substeps`` equal ones, cut at the
fractional delay's switch), the disturbance held at each piece's midpoint, the command of sample
``k − kd − 1`` before the switch and of ``k − kd`` after it, each piece an exact ZOH step; a sample inside an
interval is the state propagated exactly from the interval's start to it (the piece it falls in is cut there,
keeping that piece's held disturbance). With a motor lag (Tm > 0) the lagged torque is a third state, as in
the simulator. No interpolation: ``tests/test_limit_sensors.py`` checks it against a plant at Ts/ratio and
against the closed-form pulse response.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.errors import ConfigError
from cwstab.model import RollModel, zoh
from cwstab.simulate.plant import ImuNoise, SimplePlant, delay_split, split_interval
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray

KINDS = ("angle", "rate")
"""Channel kinds: the roll angle (rad) and the gyro's roll rate θ' (rad/s)."""


@dataclass(frozen=True)
class Channel:
    """One measured channel of the causal limit (SI units).

    Attributes
    ----------
    name : str
        ``imu0.angle``, ``imu0.rate``, ``imu1.angle`` … (the config's channel names).
    kind : str
        ``"angle"`` or ``"rate"``.
    ratio : int
        Samples per control period (the IMU rate × Ts), >= 1.
    sigma : float
        White noise per sample, rad (angle) or rad/s (rate), > 0.
    latency_s : float
        Each sample reports the motion this long before it is taken, s (>= 0).
    """

    name: str
    kind: str
    ratio: int
    sigma: float
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"sensor channel {self.name!r}: expected kind 'angle' or 'rate', got {self.kind!r}")
        if self.ratio < 1:
            raise ConfigError(f"sensor channel {self.name!r}: expected a rate ratio >= 1, got {self.ratio}")
        if not (math.isfinite(self.sigma) and self.sigma > 0.0):
            raise ConfigError(f"sensor channel {self.name!r}: expected a noise σ > 0, got {self.sigma!r}")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0.0):
            raise ConfigError(f"sensor channel {self.name!r}: expected a latency >= 0 s, got {self.latency_s!r}")

    def offsets(self, Ts: float) -> tuple[float, ...]:
        """How long before the control sample each lifted channel's motion is, s (``j·Ts/ratio + latency``)."""
        return tuple(j * Ts / self.ratio + self.latency_s for j in range(self.ratio))

    @property
    def is_plain_angle(self) -> bool:
        """Today's channel: the angle at the control rate, no latency."""
        return self.kind == "angle" and self.ratio == 1 and self.latency_s == 0.0


def responses(model: RollModel, settings: Settings, scenario: Scenario | None, n: int) -> FloatArray:
    """Sampled roll (rad) from rest: the wind of ``scenario`` alone, or (None) one 1 N·m pulse of one sample."""
    plant = SimplePlant(model, settings.mpc.Ts, 1e12, ImuNoise(0.0, 0), settings.sim.substeps)
    if scenario is None:
        plant.reset(lambda tt: np.zeros_like(tt), n)
    else:
        sc = scenario
        plant.reset(lambda tt: np.asarray(sc.tau_w(np.asarray(tt, dtype=float), settings), dtype=float), n)
    out = np.empty(n)
    for j in range(n):
        out[j] = plant.theta
        plant.advance(1.0 if scenario is None and j == 0 else 0.0)
    return out


class ExactSampler:
    """The plant's state at arbitrary times of a run, exactly as :class:`SimplePlant` integrates it.

    Parameters
    ----------
    model : RollModel
        J, K, B, Td, Tm.
    settings : Settings
        ``mpc.Ts`` and ``sim.substeps``.
    """

    def __init__(self, model: RollModel, settings: Settings) -> None:
        self.Ts = Ts = settings.mpc.Ts
        self.kd, frac = delay_split(model.delay, Ts)
        self.lengths, self.before = split_interval(Ts, settings.sim.substeps, frac)
        self.starts = np.cumsum(self.lengths) - self.lengths
        self.mid = self.starts + 0.5 * self.lengths
        if model.Tm > 0.0:
            m = model
            self.A = np.array([[0.0, 1.0, 0.0], [-m.K / m.J, -m.B / m.J, 1.0 / m.J], [0.0, 0.0, -1.0 / m.Tm]])
            self.Bu = np.array([0.0, 0.0, 1.0 / m.Tm])
            self.Bw = np.array([0.0, 1.0 / m.J, 0.0])
        else:
            A, Bc, _ = model.continuous()
            self.A, self.Bu, self.Bw = A, Bc, Bc
        self._cache: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}

    def _step(self, h: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        key = round(h, 15)
        if key not in self._cache:
            E, Gu = zoh(self.A, self.Bu, h)
            Gw = zoh(self.A, self.Bw, h)[1]
            self._cache[key] = (E, Gu, Gw)
        return self._cache[key]

    def states(
        self, n: int, wind: Callable[[FloatArray], FloatArray] | None, cmds: FloatArray, times: FloatArray
    ) -> FloatArray:
        """States (rows: θ, θ', [τa]) at ``times`` (s, each in [0, n·Ts]); 0 before t = 0.

        ``wind``: τw(t) (N·m, vectorised) or None; ``cmds``: the command of each sample (N·m, length n).
        """
        Ts, ns = self.Ts, self.A.shape[0]
        w = (
            np.asarray(wind((np.arange(n)[:, None] * Ts + self.mid[None, :]).ravel()), dtype=float).reshape(n, -1)
            if wind is not None
            else np.zeros((n, self.mid.size))
        )

        def cmd(j: int) -> float:
            return float(cmds[j]) if 0 <= j < cmds.size else 0.0

        x = np.zeros((n + 1, ns))
        for k in range(n):
            old, new = cmd(k - self.kd - 1), cmd(k - self.kd)
            xk = x[k]
            for i, h in enumerate(self.lengths):
                E, Gu, Gw = self._step(float(h))
                xk = E @ xk + Gu * (old if self.before[i] else new) + Gw * w[k, i]
            x[k + 1] = xk
        out = np.zeros((ns, times.size))
        for q, t in enumerate(np.asarray(times, dtype=float)):
            if t < 0.0:
                continue
            k = min(math.floor(t / Ts + 1e-9), n)
            s = t - k * Ts
            xk = x[k]
            if s > 1e-12 * Ts and k < n:
                old, new = cmd(k - self.kd - 1), cmd(k - self.kd)
                for i, (a, h) in enumerate(zip(self.starts, self.lengths, strict=True)):
                    if a >= s - 1e-12 * Ts:
                        break
                    E, Gu, Gw = self._step(float(min(h, s - a)))
                    xk = E @ xk + Gu * (old if self.before[i] else new) + Gw * w[k, i]
            out[:, q] = xk
        return out


def channel_samples(
    sampler: ExactSampler, settings: Settings, kind: str, offset_s: float, scenario: Scenario | None, n: int
) -> FloatArray:
    """A lifted channel's noise-free value at control samples 0 … n−1 (rad or rad/s), exactly.

    Parameters
    ----------
    sampler : ExactSampler
        The plant.
    settings : Settings
        Passed to the scenario's τw.
    kind : str
        ``"angle"`` (θ) or ``"rate"`` (θ').
    offset_s : float
        The motion is read at ``t_k − offset_s`` (s).
    scenario : Scenario or None
        The wind alone (from rest), or None: one 1 N·m command pulse at sample 0.
    n : int
        Samples.
    """
    Ts = sampler.Ts
    times = np.arange(n, dtype=float) * Ts - offset_s
    cmds = np.zeros(n)
    wind: Callable[[FloatArray], FloatArray] | None = None
    if scenario is None:
        cmds[0] = 1.0
    else:
        sc = scenario
        wind = lambda tt: np.asarray(sc.tau_w(np.asarray(tt, dtype=float), settings), dtype=float)  # noqa: E731
    x = sampler.states(n, wind, cmds, times)
    return np.asarray(x[0] if kind == "angle" else x[1], dtype=float)
