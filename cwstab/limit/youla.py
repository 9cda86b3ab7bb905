"""The Q of :mod:`cwstab.limit.causal` as a controller, to replay it in the ordinary closed-loop simulator.

``u_k = Σ_j q_j r_{k−j}`` with the innovation ``r = y − ŷ`` and ``ŷ`` the model's roll for the commands
applied so far (the internal model: ``ŷ_k = Σ_{j>=1} h_j u_{k−j}``). On the model itself this is exactly
the LTI controller the SOCP chose; the tests run it through :func:`cwstab.simulate.closed_loop.simulate` (the
fine-step plant with its fractional delay) and compare with the SOCP's predicted response. It is a
yardstick, not a flight controller: it has no sensor gate, only the command guard (a reading that is not a
finite number is replaced by the model's prediction, and the command is clipped to ±τmax).

The other way round, :func:`noise_to_torque` measures the Q of an existing controller (its torque after a small
pulse on the reading): the Youla parameter of a design, which the causal limit's "no slower than" bounds and
chatter cap are taken from.
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.base import Controller, ControllerBase
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.realisation import Realisation
from cwstab.safety import as_reading
from cwstab.simulate.plant import ImuNoise, SimplePlant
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

    def linear_realisation(self) -> Realisation:
        """The replay without its clip as a realisation (the controller K = Q (1 − P̂ Q)⁻¹ the SOCP's Q recovers).

        States ``r[k-1]`` … ``r[k-nq]`` (the innovations, rad) and ``u[k-1]`` … ``u[k-nh]`` (the commands, N·m); input
        ``theta`` (rad), output ``tau_m`` (N·m): ``r = θ − Σ_{j>=1} h_j u(k−j)``, ``u = Σ_j q_j r(k−j)``. Joined with a
        plant by :func:`cwstab.design.loop.closed_loop`, its loop on the model itself gives ``θ = d + h∗(q∗d)``.
        """
        q, h = self.q, self.h
        nq, nh = q.size, h.size
        m = nq + nh
        yhat = np.zeros(m)  # ŷ(k) as a row over the state
        yhat[nq : nq + nh - 1] = h[1:]
        # the state's unit rows, with θ as column 0: r(k) and u(k) as rows over (θ, state)
        r = np.r_[1.0, -yhat]
        u = q[0] * r
        u[1:nq] += q[1:]
        rows = np.zeros((m, m + 1))
        rows[0] = r
        rows[1:nq, 1:nq] = np.eye(nq - 1)
        rows[nq] = u
        rows[nq + 1 :, nq + 1 : m] = np.eye(nh - 1)
        states = (*(f"r[k-{j}]" for j in range(1, nq + 1)), *(f"u[k-{j}]" for j in range(1, nh + 1)))
        return Realisation(rows[:, 1:], rows[:, :1], u[None, 1:], u[None, :1], ("theta",), ("tau_m",), states, self.Ts)


def noise_to_torque(controller: Controller, model: RollModel, settings: Settings, n: int) -> FloatArray:
    """Q of an existing controller: its torque (N·m/rad) after a small pulse on the reading, in closed loop.

    Parameters
    ----------
    controller : Controller
        Reset here. The pulse (1e-5 rad) stays far inside its sensor gate, so for a linear controller the
        result is its Q exactly (σ‖q‖ is then its steady-state torque chatter, N·m). Build it with stale-reading
        detection off (``[safety] stale_samples = 0``): the noise-free probe repeats 0.0 while the delayed
        plant is still, which a frozen-IMU check would reject; a probe with any reading rejected is an error.
    model : RollModel
        The plant it runs against (noise-free).
    settings : Settings
        Ts and the simulator's substeps.
    n : int
        Samples (taps) returned.
    """
    controller.reset()
    plant = SimplePlant(model, settings.mpc.Ts, 1e12, ImuNoise(0.0, 0), settings.sim.substeps)
    plant.reset(lambda tt: np.zeros_like(tt), n)
    eps = 1e-5
    u = np.empty(n)
    for k in range(n):
        u[k] = controller.step(plant.theta + (eps if k == 0 else 0.0))
        plant.advance(u[k])
    if controller.rejected_samples:
        raise ConfigError(
            f"noise_to_torque: the sensor gate rejected {controller.rejected_samples} probe readings, so the "
            "result is not the controller's Q; build it with [safety] stale_samples = 0"
        )
    return np.asarray(u / eps, dtype=float)
