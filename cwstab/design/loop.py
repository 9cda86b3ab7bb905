"""A controller's linear part and discrete plants as ONE linear loop, by interconnecting their realisations.

A controller family gives its linear part (no saturation, no gate) as a :class:`~cwstab.realisation.Realisation`
with input ``theta`` and the commands already sent ``tau_m[k-1]`` … ``tau_m[k-n]``, output ``tau_m``
(:func:`mpc_realisation` here for the MPC; ``linear_realisation()`` of the PID, ``pid_ff`` and the Youla replay).
:func:`plant_realisation` is the plants with their delay line, ``x⁺ = A_p x + Σ_j W_j τm(k−j) + Bw τw`` with
the plant's own taps ``W`` (``B0_p`` at its ``kd_p``, ``B1_p`` at ``kd_p + 1``); :func:`closed_loop` joins the
two with :func:`cwstab.realisation.interconnect` (the one routine of the review, its margins and robustness
grid, the sweep's verdict and the python-control views) into ``s(k+1) = M s(k) + E τw(k)`` on::

    s = (x (2) | b (n) | controller states),   b = (τm(k−1), …, τm(k−n))

``b`` is shared by the plant's delay and the controller's buffer. For the MPC the controller states are the
observer's ``x̂`` (the structure's states: 3, or 4 with the ramp or gust model) and the filtered wind estimate ``τf``:
``τf⁺ = (1−α) τf + α x̂₃``; ``τm(k) = k·(Φx x̂₁₂ + Φb b + γ τf⁺ [+ Γ_w x̂[3:]]) − τf⁺``;
``x̂⁺ = A_a x̂ + B0_a τm(k−kd) + B1_a τm(k−kd−1) + L (θ − x̂₁)``. The plant may differ from the design model
(robustness grid, delay margin) while the controller keeps its design gains and delay. Many plants are
handled at once as stacked ``(N, m, m)`` arrays.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.lift import lift_names, lift_ratio, lifted_outputs, plant_lift
from cwstab.errors import DesignError
from cwstab.estimators.imu.realisation import imu_realisation
from cwstab.estimators.observer import observer_realisation
from cwstab.model import DiscreteRollModel, RollModel
from cwstab.realisation import Realisation, command, commands_read, interconnect, past_commands, static_gain
from cwstab.validate import FloatArray


def mpc_realisation(design: EstimationMPCDesign) -> Realisation:
    """The unconstrained MPC's linear part: the observer's realisation closed with the explicit law.

    The law is static, ``τm(k) = k·(Φx x̂₁₂ + Φb b + γ τf⁺ [+ Γ_w x̂[3:]]) − τf⁺``; joined with
    :func:`cwstab.estimators.observer.observer_realisation` (its ``tau_m`` input, with no delay, is this
    output). States ``(x̂, τf)``; inputs ``theta`` and ``tau_m[k-1]`` … ``tau_m[k-n]``; output ``tau_m``.
    """
    k, nb = design.mpc.k_first, design.dm.n_buffer
    obs = observer_realisation(design.estimator) if design.sensing is None else imu_realisation(design.sensing)
    names = ["x_hat[0]", "x_hat[1]", *(command(j) for j in range(1, nb + 1)), "tau_f"]
    row = [*(k @ design.mpc.Phi[:, :2]), *(k @ design.mpc.Phi[:, 2:]), float(k @ design.mpc.gamma) - 1.0]
    for j, g in enumerate(design.mpc.gain_wind):  # the wind states after the torque: the predicted rest of the wind
        names.append(f"x_hat[{3 + j}]")
        row.append(float(g))
    law = static_gain(np.array([row]), names, ["tau_m"], design.Ts)
    measured = [i for i in obs.inputs if i.startswith(("theta", "rate"))]
    inputs = [*measured, *(command(j) for j in range(1, nb + 1))]
    return interconnect([obs, law], inputs=inputs, outputs=["tau_m"])


def plant_realisation(
    plants: PlantBatch, n: int | None = None, gain: FloatArray | float = 1.0, ratio: int = 1
) -> Realisation:
    """The plants with their input delay, batched: states ``(θ, θ', tau_m[k-1] … tau_m[k-n])``.

    Inputs ``tau_m`` (N·m), ``tau_w`` (N·m) and ``imu_noise`` (rad, added to the reading); outputs ``theta`` (the
    reading, rad), ``rate`` (θ', rad/s: the gyro's signal) and the commands already sent ``tau_m[k-j]``:
    ``x⁺ = A x + Σ_j g W_j τm(k−j) + Bw τw``. ``n``
    (>= the plants' taps) is the buffer length, ``gain`` (scalar or (N,)) the factor ``g`` on the plant input.
    """
    n = plants.n if n is None else n
    if n < plants.n:
        raise DesignError(f"loop buffer: plants need n >= {plants.n}, got {n}")
    N = plants.A.shape[0]
    W = plants.W if np.ndim(gain) == 0 and gain == 1.0 else plants.W * np.broadcast_to(gain, (N,))[:, None, None]
    m = 2 + n
    A = np.zeros((N, m, m))
    A[:, :2, :2] = plants.A
    A[:, :2, 2 : 2 + plants.n] = W[:, 1:, :].transpose(0, 2, 1)
    j = np.arange(1, n)
    A[:, 2 + j, 1 + j] = 1.0  # b⁺ = (τm(k), b₁ … b_{n−1})
    B = np.zeros((N, m, 3))
    B[:, :2, 0] = W[:, 0]
    B[:, :2, 1] = plants.Bw
    if n:
        B[:, 2, 0] = 1.0
    C, D = _plant_output(n)
    bufs = past_commands(n)
    outputs: tuple[str, ...] = ("theta", "rate", *bufs)
    if ratio > 1:  # a multi-rate estimator reads the plant between the control samples (cwstab.design.lift)
        if plants.params is None:
            raise DesignError("loop: these plants carry no parameters, so their intersample outputs are unknown")
        J, K, B_, Td = (plants.params[:, c] for c in range(4))
        fast = discretize_batch(J, K, B_, Td, plants.Ts / ratio)
        Cl, Dl = lifted_outputs(plant_lift(fast.A, fast.W, fast.Bw, ratio, n), n, gain)
        C = np.concatenate([np.broadcast_to(C, (N, *C.shape)), Cl], axis=1)
        D = np.concatenate([np.broadcast_to(D, (N, *D.shape)), Dl], axis=1)
        outputs = (*outputs, *(name for names in lift_names(ratio) for name in names))
    return Realisation(A, B, C, D, ("tau_m", "tau_w", "imu_noise"), outputs, ("theta", "theta_dot", *bufs), plants.Ts)


@functools.lru_cache(maxsize=64)
def _plant_output(n: int) -> tuple[FloatArray, FloatArray]:
    """C and D of the plant with ``n`` buffered commands: the reading ``θ + imu_noise``, the rate θ' and the buffer."""
    C = np.zeros((2 + n, 2 + n))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    C[2:, 2:] = np.eye(n)
    D = np.zeros((2 + n, 3))
    D[0, 2] = 1.0
    C.flags.writeable = D.flags.writeable = False
    return C, D


def closed_loop(controller: Realisation, plants: PlantBatch, gain: FloatArray | float = 1.0) -> Realisation:
    """The controller's realisation on each plant (the one interconnection of the review and the sweep).

    The plants must be discretised at the controller's sample time. The buffer is as long as the longer of the
    plants' taps and the commands the controller reads; state ``(θ, θ', τm(k−1) … τm(k−n), controller states)``,
    inputs ``tau_w`` and ``imu_noise``, outputs ``theta`` and ``tau_m``; batched (N, …).
    """
    if not math.isclose(plants.Ts, controller.dt, rel_tol=0.0, abs_tol=1e-12):
        raise DesignError(f"loop: plants at Ts = {plants.Ts} s, controller at {controller.dt} s")
    n = max(plants.n, commands_read(controller))
    ratio = lift_ratio(controller.inputs)  # > 1: the controller reads the plant between the samples
    return interconnect([plant_realisation(plants, n, gain, ratio), controller], outputs=["theta", "tau_m"])


def loop_matrices(controller: Realisation, plants: PlantBatch, gain: FloatArray | float = 1.0) -> FloatArray:
    """Stacked loop matrices ``(N, m, m)`` (``A`` of :func:`closed_loop`) of ``controller`` on each plant.

    ``gain`` (scalar or (N,)) multiplies the plant input (for the gain margin).
    """
    return closed_loop(controller, plants, gain).A


@dataclass(frozen=True, eq=False)
class PlantBatch:
    """``N`` discrete plants at one sample time: ``x⁺ = A x + Σ_j W_j τm(k−j) + Bw τw``.

    Attributes
    ----------
    A : (N, 2, 2) array
    W : (N, n + 1, 2) array
        Input taps: ``W[:, j]`` multiplies the command sent ``j`` samples ago, rad (or rad/s) per N·m.
    Bw : (N, 2) array
        Wind-torque input, per N·m.
    Ts : float
        Sample time, s.
    params : (N, 4) array or None
        The physical parameters (J, K, B, Td) the plants were discretised from (what the intersample maps of a
        multi-rate loop are computed from: :mod:`cwstab.design.lift`); None when unknown.
    """

    A: FloatArray
    W: FloatArray
    Bw: FloatArray
    Ts: float = math.nan
    params: FloatArray | None = None

    @property
    def n(self) -> int:
        """Buffer length the taps need."""
        return int(self.W.shape[1]) - 1


def discretize_batch(J: FloatArray, K: FloatArray, B: FloatArray, Td: FloatArray, Ts: float) -> PlantBatch:
    """Vectorised :meth:`cwstab.model.RollModel.discretize` of many plants (exact ZOH, fractional delay).

    Parameters
    ----------
    J, K, B : (N,) arrays
        Inertia kg·m², stiffness N·m/rad, damping N·m·s/rad.
    Td : (N,) array
        Input delays, s (>= 0).
    Ts : float
        Sample time, s.
    """
    J, K, B, Td = (np.asarray(v, dtype=float).ravel() for v in (J, K, B, Td))
    N = J.size
    kd = np.floor(Td / Ts + 1e-9).astype(int)
    frac = Td - kd * Ts
    frac[frac < 1e-9 * Ts] = 0.0
    Mc = np.zeros((N, 3, 3))
    Mc[:, 0, 1] = 1.0
    Mc[:, 1, 0] = -K / J
    Mc[:, 1, 1] = -B / J
    Mc[:, 1, 2] = 1.0 / J

    def zoh(h: FloatArray) -> FloatArray:
        return expm_batch(Mc * h[:, None, None])

    full = zoh(np.full(N, Ts))
    late = zoh(Ts - frac)
    early = zoh(frac)
    B0 = late[:, :2, 2]
    B1 = np.einsum("nij,nj->ni", late[:, :2, :2], early[:, :2, 2])
    n = int(np.max(kd + (frac > 0)))
    W = np.zeros((N, n + 1, 2))
    idx = np.arange(N)
    W[idx, kd] += B0
    has1 = frac > 0
    W[idx[has1], kd[has1] + 1] += B1[has1]
    params = np.stack([J, K, B, Td], axis=1)
    return PlantBatch(A=full[:, :2, :2].copy(), W=W, Bw=full[:, :2, 2].copy(), Ts=Ts, params=params)


def expm_batch(M: FloatArray) -> FloatArray:
    """Matrix exponentials of stacked small matrices ``(N, n, n)`` by scaling, Taylor and squaring.

    ``scipy.linalg.expm`` on a stack is slow (≈ 3 ms per 3 × 3 matrix); this is exact to rounding:
    after scaling every matrix to 1-norm <= 1/2, the 18-term Taylor remainder is below 1e-22.
    """
    M = np.asarray(M, dtype=float)
    norm = float(np.max(np.abs(M).sum(axis=-2))) if M.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    X = M / 2.0**s
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    E = eye.copy()
    term = eye.copy()
    for i in range(1, 19):
        term = term @ X / i
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def spectral_radii(M: FloatArray) -> FloatArray:
    """Largest eigenvalue modulus of each stacked matrix ``(N, m, m) -> (N,)``."""
    return np.asarray(np.max(np.abs(np.linalg.eigvals(M)), axis=-1), dtype=float)


def model_batch(model: RollModel, Ts: float, *, J: Any = 1.0, K: Any = 1.0, B: Any = 1.0, dTd: Any = 0.0) -> PlantBatch:
    """Plants scaled from ``model``: J, K, B times the factors, ``dTd`` seconds added to the delay (broadcast)."""
    Jf, Kf, Bf, dT = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (J, K, B, dTd)))
    return discretize_batch(
        model.J * Jf.ravel(), model.K * Kf.ravel(), model.B * Bf.ravel(), np.maximum(model.delay + dT.ravel(), 0.0), Ts
    )


def plant_from_discrete(dm: DiscreteRollModel, n: int | None = None) -> PlantBatch:
    """One plant (a batch of 1) from a :class:`DiscreteRollModel`, taps for a buffer of ``n`` commands."""
    n = dm.n_buffer if n is None else n
    W = np.zeros((1, n + 1, 2))
    W[0, dm.kd] += dm.B0
    if dm.n_buffer > dm.kd:
        W[0, dm.kd + 1] += dm.B1
    m = dm.model
    params = np.array([[m.J, m.K, m.B, dm.kd * dm.Ts + dm.frac]])
    return PlantBatch(A=dm.A[None].copy(), W=W, Bw=dm.Bw[None].copy(), Ts=dm.Ts, params=params)
