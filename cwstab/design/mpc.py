"""MPC prediction past the input delay, the explicit unconstrained gain and the condensed QP data.

The nominal (wind-cancelled) model is written delay-free on ``z = (θ, θ', τm(k−1), …, τm(k−n))``
(see :meth:`cwstab.model.DiscreteRollModel.delay_chain`). The predicted outputs
``Y = [y(k+kd+1) … y(k+kd+Np)]`` are affine in the planned commands ``U = [u(k) … u(k+Np−1)]``::

    Y = F(k) + G U,      F(k) = Φ z(k) + γ τ̂w(k)

where the applied torque is ``τm = u − τ̂w`` (feed-forward) and τ̂w is held constant over the
horizon (persistence). A wind-torque structure with more wind states ``x̂[3:] = (w₁ … w_m)`` (the ramp's
torque rate, ``[observer] disturbance``) predicts the torque over the horizon as ``τ̂w + Σ_i c_ij w_i`` with
``c_ij = e₁ᵀ A_wʲ e_{i+1}``, the observer's own prediction (its rows:
:meth:`cwstab.estimators.spec.DisturbanceStructure.horizon`), and ``F(k) = Φ z(k) + γ τ̂w(k) + Γ_w x̂[3:](k)``,
one column of ``Γ_w`` per such state; only τ̂w is fed forward, the MPC answers the predicted rest.
The cost is ``YᵀQcY + UᵀRcU``.

Move blocking (``[mpc] blocks``): the plan is ``U = T w`` with ``T`` (Np × nw) holding one column of
ones per block, so the free moves are ``w`` (nw = number of blocks; no blocking: T = I). The
Hessian in the moves is ``H = TᵀGᵀQcGT + TᵀRcT``; the unconstrained optimum is
``w = −H⁻¹TᵀGᵀQc F``, i.e. ``U = K_full F`` with ``K_full = −T H⁻¹ TᵀGᵀQc``, and only its first row
is applied (the first block's move). The explicit gain, the QP (cwstab.design.qp) and the review
all use this one parametrisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.config import MPCSettings
from cwstab.errors import DesignError
from cwstab.model import DiscreteRollModel
from cwstab.validate import FloatArray

THETA_UNIT = 1e-3
"""The unit the output weight q_theta refers to: 1 mrad."""
TORQUE_UNIT = 100.0
"""The unit the input weight r_torque refers to: 100 N·m."""


@dataclass(frozen=True, eq=False)
class MPCDesign:
    """Prediction matrices and gains of the estimation-based MPC.

    Attributes
    ----------
    Np : int
        Horizon, samples.
    Phi : (Np, nz) array
        Free response of the outputs to the delay-chain state z, rad per state unit.
    gamma : (Np,) array
        Output response to a constant wind estimate under feed-forward, rad/(N·m).
    G : (Np, Np) array
        Forced response of the outputs to U, rad/(N·m) (lower triangular).
    Qc, Rc : (Np,) arrays
        Diagonals of the output weight (1/rad²) and input weight (1/(N·m)²).
    H : (nw, nw) array
        Hessian in the free moves, ``TᵀGᵀQcGT + TᵀRcT`` (``GᵀQcG + Rc`` without blocking), 1/(N·m)².
    K_full : (Np, Np) array
        ``−T H⁻¹ TᵀGᵀQc``: maps F to the unconstrained optimal U, N·m/rad.
    k_first : (Np,) array
        First row of ``K_full``: ``u(k) = k_first · F(k)``.
    T : (Np, nw) array or None
        Move-blocking matrix, ``U = T w``; None means the identity (no blocking; e.g. an MPCDesign
        rebuilt from a file that does not carry T).
    gamma_wind : (Np, m) array or None
        Output response to the wind states after the torque, ``x̂[3:]`` (the ramp's torque rate ṙ̂: rad/(N·m/s)),
        one column each; None with the torque alone (the constant wind model).
    """

    Np: int
    Phi: FloatArray
    gamma: FloatArray
    G: FloatArray
    Qc: FloatArray
    Rc: FloatArray
    H: FloatArray
    K_full: FloatArray
    k_first: FloatArray
    T: FloatArray | None = None
    gamma_wind: FloatArray | None = None

    @property
    def gamma_rate(self) -> FloatArray | None:
        """The first column of :attr:`gamma_wind` (the ramp's ``γ_r``), None without it."""
        return None if self.gamma_wind is None else np.ascontiguousarray(self.gamma_wind[:, 0])

    @property
    def n_wind(self) -> int:
        """Wind states after the torque the prediction reads (columns of :attr:`gamma_wind`)."""
        return 0 if self.gamma_wind is None else int(self.gamma_wind.shape[1])

    @property
    def blocking(self) -> FloatArray:
        """``T`` (Np × nw); the identity when None (no move blocking)."""
        return np.eye(self.Np) if self.T is None else np.asarray(self.T, dtype=float)

    @property
    def n_moves(self) -> int:
        """Free moves nw (columns of T)."""
        return int(self.blocking.shape[1])

    @property
    def GT(self) -> FloatArray:
        """Forced response of the outputs to the moves, ``G T`` (Np × nw), rad/(N·m)."""
        return np.asarray(self.G @ self.blocking, dtype=float)

    def free_response(self, z: FloatArray, tau_w_hat: float, wind: FloatArray | None = None) -> FloatArray:
        """``F(k) = Φ z + γ τ̂w (+ Γ_w w)`` (rad); ``wind`` the wind states after the torque, ``x̂[3:]``."""
        F = self.Phi @ z + self.gamma * tau_w_hat
        return F + self.gamma_wind @ np.asarray(wind, dtype=float) if self.gamma_wind is not None else F

    @property
    def gain_wind(self) -> FloatArray:
        """Gains of the state-feedback form on the wind states after the torque, ``k_first Γ_w`` ((m,); empty)."""
        if self.gamma_wind is None:
            return np.zeros(0)
        return np.array([float(self.k_first @ np.ascontiguousarray(g)) for g in self.gamma_wind.T])

    @property
    def gain_z(self) -> FloatArray:
        """State-feedback form: ``u(k) = gain_z · z + gain_w · τ̂w``; N·m per state unit."""
        return self.k_first @ self.Phi

    @property
    def gain_w(self) -> float:
        """Wind-estimate gain of the state-feedback form (dimensionless)."""
        return float(self.k_first @ self.gamma)


def prediction_matrices(dm: DiscreteRollModel, Np: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Φ, γ, G)`` for outputs ``y(k+kd+1 … k+kd+Np)`` of the delay chain.

    Parameters
    ----------
    dm : DiscreteRollModel
        The discrete model (its delay chain gives the prediction past the delay).
    Np : int
        Horizon length in samples (>= 1).
    """
    Phi, gamma, G, _ = _prediction(dm, Np, None)
    return Phi, gamma, G


def _prediction(
    dm: DiscreteRollModel, Np: int, torque_rows: FloatArray | None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    if Np < 1:
        raise DesignError(f"mpc.Np: expected >= 1, got {Np}")
    Az, Bz, Ez, Cz = dm.delay_chain()
    nz = Az.shape[0]
    d = dm.kd
    n_rows = d + Np
    # Markov parameters of the chain: y(k+i) = Cz Az^i z + sum_j Cz Az^(i-1-j) (Bz τm(k+j) + Ez τw)
    CA = np.empty((n_rows + 1, nz))
    CA[0] = Cz[0]
    for i in range(1, n_rows + 1):
        CA[i] = CA[i - 1] @ Az
    markov_b = CA[:-1] @ Bz  # h_i = Cz Az^i Bz, i = 0..n_rows-1
    markov_e = CA[:-1] @ Ez
    rows = np.arange(d + 1, d + Np + 1)  # output indices i = d+1 .. d+Np
    Phi = CA[rows]
    G = np.zeros((Np, Np))
    for r, i in enumerate(rows.tolist()):
        for j in range(min(i, Np)):
            G[r, j] = markov_b[i - 1 - j]
    # wind held at τ̂w; applied torque τm(k+j) = u(k+j) − τ̂w for every planned j >= 0
    wind_direct = np.array([markov_e[:i].sum() for i in rows])
    ff = np.array([markov_b[:i].sum() for i in rows])  # response to −τ̂w on all inputs from k on
    gamma = wind_direct - ff
    if torque_rows is None:
        return Phi, gamma, G, None
    # τw(k+j) = τ̂w + Σ_s c_sj w_s (row j of torque_rows); y(k+i) gets Σ_{j<i} markov_e[i−1−j] c_sj w_s
    if torque_rows.ndim != 2 or torque_rows.shape[0] < n_rows:
        raise DesignError(f"mpc: the wind's horizon rows have shape {torque_rows.shape}, expected ({n_rows}, m)")
    cols = [np.ascontiguousarray(torque_rows[:n_rows, s]) for s in range(torque_rows.shape[1])]
    gamma_wind = np.array([[markov_e[:i][::-1] @ c[:i] for c in cols] for i in rows]).reshape(Np, len(cols))
    return Phi, gamma, G, gamma_wind


def cost_weights(settings: MPCSettings) -> tuple[FloatArray, FloatArray]:
    """Diagonals ``(Qc, Rc)`` in SI units from the settings' normalised weights."""
    Np = settings.Np
    Qc = np.full(Np, settings.q_theta / THETA_UNIT**2)
    Qc[-1] *= settings.terminal_weight
    Rc = np.full(Np, settings.r_torque / TORQUE_UNIT**2)
    return Qc, Rc


def blocking_matrix(Np: int, blocks: tuple[int, ...] = ()) -> FloatArray:
    """``T`` (Np × nw): column j is one on the samples of block j; the identity when ``blocks`` is empty."""
    if not blocks:
        return np.eye(Np)
    if sum(blocks) != Np or min(blocks) < 1:
        raise DesignError(f"mpc.blocks: expected positive block lengths summing to Np = {Np}, got {list(blocks)}")
    T = np.zeros((Np, len(blocks)))
    start = 0
    for j, b in enumerate(blocks):
        T[start : start + b, j] = 1.0
        start += b
    return T


def design_mpc(dm: DiscreteRollModel, settings: MPCSettings, torque_rows: FloatArray | None = None) -> MPCDesign:
    """Build the prediction, the Hessian in the free moves and the explicit unconstrained gain.

    ``torque_rows``: ``(kd + Np, m)``, the wind torque at k + j per unit of each wind state after the torque
    (:meth:`cwstab.estimators.spec.DisturbanceStructure.horizon`; adds ``Γ_w``); None: the torque alone.
    """
    if abs(dm.Ts - settings.Ts) > 1e-12:
        raise DesignError(f"mpc.Ts: model discretised at {dm.Ts} s but settings ask {settings.Ts} s")
    Phi, gamma, G, gamma_wind = _prediction(dm, settings.Np, torque_rows)
    Qc, Rc = cost_weights(settings)
    T = blocking_matrix(settings.Np, settings.horizon_blocks)
    GT = G @ T
    H = GT.T @ (Qc[:, None] * GT) + T.T @ (Rc[:, None] * T)
    H = 0.5 * (H + H.T)
    try:
        chol = np.asarray(np.linalg.cholesky(H), dtype=float)
    except np.linalg.LinAlgError:
        raise DesignError("mpc: the Hessian H = TᵀGᵀQcGT + TᵀRcT is not positive definite") from None
    GtQ = np.asarray(GT.T * Qc, dtype=float)
    K_full = -T @ _chol_solve(chol, GtQ)
    return MPCDesign(
        Np=settings.Np,
        Phi=Phi,
        gamma=gamma,
        G=G,
        Qc=Qc,
        Rc=Rc,
        H=H,
        K_full=K_full,
        k_first=K_full[0].copy(),
        T=T,
        gamma_wind=gamma_wind,
    )


def _chol_solve(chol: FloatArray, rhs: FloatArray) -> FloatArray:
    y = np.linalg.solve(chol, rhs)
    return np.asarray(np.linalg.solve(chol.T, y), dtype=float)
