"""The Q of :mod:`cwstab.limit.causal` as a controller, to replay it in the ordinary closed-loop simulator.

``u_k = Σ_j q_j r_{k−j}`` with the innovation ``r = y − ŷ`` and ``ŷ`` the model's roll for the commands
applied so far (the internal model: ``ŷ_k = Σ_{j>=1} h_j u_{k−j}``). On the model itself this is exactly
the LTI controller the SOCP chose; the tests run it through :func:`cwstab.simulate.closed_loop.simulate` (the
fine-step plant with its fractional delay) and compare with the SOCP's predicted response. It is a
yardstick, not a flight controller: it has no sensor gate, only the command guard (a reading that is not a
finite number is replaced by the model's prediction, and the command is clipped to ±τmax).
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.controllers.base import ControllerBase
from cwstab.safety import as_reading
from cwstab.validate import FloatArray


class YoulaReplay(ControllerBase):
    """Replay of an FIR Youla parameter.

    Parameters
    ----------
    q : array
        Taps of Q, N·m/rad, one per sample.
    h : array
        The model's sampled roll response to one 1 N·m pulse of one sample, rad (``h[0]`` = 0 with any delay).
    Ts : float
        Sample time, s.
    tau_max : float
        Command bound, N·m.
    """

    name = "youla_replay"

    def __init__(self, q: FloatArray, h: FloatArray, Ts: float, tau_max: float) -> None:
        self.q = np.asarray(q, dtype=float)
        self.h = np.asarray(h, dtype=float)
        self.Ts = Ts
        self.tau_max = tau_max
        self.reset()

    def reset(self) -> None:
        """Zero innovation and command history."""
        self._r = np.zeros(self.q.size)
        self._u = np.zeros(self.h.size)

    def step(self, y: float) -> float:
        """Innovation, FIR, clip (N·m)."""
        yhat = float(self.h[1:] @ self._u[:-1])
        reading = as_reading(y)
        r = reading - yhat if math.isfinite(reading) else 0.0
        self._r = np.roll(self._r, 1)
        self._r[0] = r
        u = float(np.clip(self.q @ self._r, -self.tau_max, self.tau_max))
        self._u = np.roll(self._u, 1)
        self._u[0] = u
        return u
