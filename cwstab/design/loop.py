"""The unconstrained estimation-based MPC and a discrete plant as ONE linear loop.

The unconstrained controller (:class:`cwstab.controllers.mpc.EstimationMPC` without a QP, no
saturation) and the discrete plant form ``s(k+1) = M s(k) + E τw(k)`` on::

    s = (x (2) | b (n) | x̂ (na) | τf (1)),   b = (τm(k−1), …, τm(k−n))

``x = (θ, θ')`` is the plant state, ``b`` the commands already sent (shared by the plant's delay
and the controller's buffer), ``x̂`` the observer state (na = 3, or 4 with the ramp wind model) and ``τf``
the filtered wind estimate. Row by row, from ``EstimationMPC.step``: ``τf⁺ = (1−α) τf + α x̂₃``;
``τm(k) = k·(Φx x̂₁₂ + Φb b + γ τf⁺ [+ γ_r x̂₄]) − τf⁺``;
``x̂⁺ = A_a x̂ + B0_a τm(k−kd) + B1_a τm(k−kd−1) + L (θ − x̂₁)``; ``b⁺ = (τm(k), b₁ … b_{n−1})``;
``x⁺ = A_p x + Σ_j W_j τm(k−j)`` with the plant's own taps ``W`` (``B0_p`` at its ``kd_p``, ``B1_p``
at ``kd_p + 1``). The plant may differ from the design model (robustness grid, delay margin) while
the controller keeps its design gains and delay. Many plants are handled at once as stacked
``(N, m, m)`` arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import DesignError
from cwstab.model import DiscreteRollModel, RollModel
from cwstab.validate import FloatArray


@dataclass(frozen=True, eq=False)
class LoopStructure:
    """The controller's part of the loop matrix, for a buffer of ``n`` sent commands.

    Attributes
    ----------
    n : int
        Buffer length (>= the controller's and every plant's ``n_buffer``).
    base : (m, m) array
        Loop matrix without the plant rows' dynamics (rows 0–1 zero), m = n + 3 + na.
    r : (m,) array
        ``τm(k) = r · s(k)``: the unsaturated command as a function of the loop state, N·m per state unit.
    na : int
        Observer states (3 constant wind model, 4 ramp).
    """

    n: int
    base: FloatArray
    r: FloatArray
    na: int = 3

    @property
    def m(self) -> int:
        """Loop state dimension."""
        return self.n + 3 + self.na


def loop_structure(design: EstimationMPCDesign, n: int | None = None) -> LoopStructure:
    """Controller rows of the loop matrix (see the module docstring) with a buffer of ``n`` commands."""
    nbc = design.dm.n_buffer
    n = nbc if n is None else n
    if n < nbc:
        raise DesignError(f"loop buffer: expected n >= {nbc}, got {n}")
    na = design.aug.n
    m = n + 3 + na
    bi, xh, tf = 2, 2 + n, 2 + n + na
    k = design.mpc.k_first
    phi_x, phi_b, gamma = design.mpc.Phi[:, :2], design.mpc.Phi[:, 2:], design.mpc.gamma
    alpha = design.wind_alpha
    a_f = np.zeros(m)
    a_f[tf] = 1.0 - alpha
    a_f[xh + 2] = alpha
    r = np.zeros(m)
    r[xh : xh + 2] = k @ phi_x
    r[bi : bi + nbc] += k @ phi_b
    r += (float(k @ gamma) - 1.0) * a_f
    if design.mpc.gamma_rate is not None:
        r[xh + 3] += float(k @ design.mpc.gamma_rate)
    M = np.zeros((m, m))
    add_observer_rows(M, design, r, bi, xh)
    if n:
        add_buffer_rows(M, r, bi, n)
    M[tf] = a_f
    return LoopStructure(n=n, base=M, r=r, na=na)


def add_observer_rows(M: FloatArray, design: EstimationMPCDesign, r: FloatArray, bi: int, xh: int) -> None:
    """Write the observer rows ``x̂⁺ = (A_a − L C_a) x̂ + L θ + B0_a τm(k−kd) + B1_a τm(k−kd−1)`` into ``M``.

    ``r`` is the command row (``τm(k) = r · s``, used when the design's delay is 0 samples), ``bi`` and ``xh``
    the loop-state indices of the buffer's first command and of the observer's first state; θ is state 0.
    """
    nbc, kdc = design.dm.n_buffer, design.dm.kd
    aug, L = design.aug, design.observer.L
    ox = slice(xh, xh + aug.n)
    M[ox, ox] = aug.A - np.outer(L, aug.C[0])
    M[ox, 0] += L
    if kdc == 0:
        M[ox] += np.outer(aug.B0, r)
    else:
        M[ox, bi + kdc - 1] += aug.B0
    if nbc > kdc:
        M[ox, bi + kdc] += aug.B1


def add_buffer_rows(M: FloatArray, r: FloatArray, bi: int, n: int) -> None:
    """Write the command buffer's rows into ``M``: ``b⁺ = (r · s, b₁ … b_{n−1})`` from loop-state index ``bi`` on."""
    M[bi] = r
    for i in range(1, n):
        M[bi + i, bi + i - 1] = 1.0


def with_plant_rows(base: FloatArray, r: FloatArray, A: FloatArray, W: FloatArray) -> FloatArray:
    """``base`` stacked once per plant with the plant rows written: ``x⁺ = A x + W_0 (r · s) + Σ_{j≥1} W_j b_j``.

    ``A`` (N, 2, 2), ``W`` (N, n + 1, 2) the plants' input taps (:class:`PlantBatch`), the buffer ``b`` from
    loop-state index 2 on; returns (N, m, m).
    """
    n = int(W.shape[1]) - 1
    M = np.repeat(base[None], A.shape[0], axis=0)
    M[:, :2, :2] = A
    M[:, :2, :] += W[:, 0, :, None] * r[None, None, :]
    M[:, :2, 2 : 2 + n] += W[:, 1:, :].transpose(0, 2, 1)
    return M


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
    """

    A: FloatArray
    W: FloatArray
    Bw: FloatArray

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
    return PlantBatch(A=full[:, :2, :2].copy(), W=W, Bw=full[:, :2, 2].copy())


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


def loop_matrices(ls: LoopStructure, plants: PlantBatch, gain: FloatArray | float = 1.0) -> FloatArray:
    """Stacked loop matrices ``(N, m, m)`` of the controller in ``ls`` on each plant of ``plants``.

    ``gain`` (scalar or (N,)) multiplies the plant input (for the gain margin).
    """
    if plants.n > ls.n:
        raise DesignError(f"loop buffer: plants need n >= {plants.n}, structure has {ls.n}")
    N = plants.A.shape[0]
    g = np.broadcast_to(np.asarray(gain, dtype=float), (N,))
    return with_plant_rows(ls.base, ls.r, plants.A, plants.W * g[:, None, None])


def wind_input(ls: LoopStructure, plants: PlantBatch) -> FloatArray:
    """``E`` of ``s⁺ = M s + E τw`` for each plant, (N, m)."""
    E = np.zeros((plants.A.shape[0], ls.m))
    E[:, :2] = plants.Bw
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
    return PlantBatch(A=dm.A[None].copy(), W=W, Bw=dm.Bw[None].copy())
