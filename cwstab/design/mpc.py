"""MPC prediction past the input delay, the explicit unconstrained gain and the condensed QP data.

The nominal (wind-cancelled) model is written delay-free on ``z = (θ, θ', τm(k−1), …, τm(k−n))``
(see :meth:`cwstab.model.DiscreteRollModel.delay_chain`). The predicted outputs
``Y = [y(k+kd+1) … y(k+kd+Np)]`` are affine in the planned commands ``U = [u(k) … u(k+Np−1)]``::

    Y = F(k) + G U,      F(k) = Φ z(k) + γ τ̂w(k)

where the applied torque is ``τm = u − τ̂w`` (feed-forward) and τ̂w is held constant over the
horizon (persistence). The cost is ``YᵀQcY + UᵀRcU``, ``H = GᵀQcG + Rc``; the unconstrained
optimum is ``U = −H⁻¹GᵀQc F`` and only its first row is applied.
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
    H : (Np, Np) array
        ``GᵀQcG + Rc``, 1/(N·m)².
    K_full : (Np, Np) array
        ``−H⁻¹GᵀQc``: maps F to the unconstrained optimal U, N·m/rad.
    k_first : (Np,) array
        First row of ``K_full``: ``u(k) = k_first · F(k)``.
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

    def free_response(self, z: FloatArray, tau_w_hat: float) -> FloatArray:
        """``F(k) = Φ z + γ τ̂w`` (rad)."""
        return self.Phi @ z + self.gamma * tau_w_hat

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
    return Phi, gamma, G


def cost_weights(settings: MPCSettings) -> tuple[FloatArray, FloatArray]:
    """Diagonals ``(Qc, Rc)`` in SI units from the settings' normalised weights."""
    Np = settings.Np
    Qc = np.full(Np, settings.q_theta / THETA_UNIT**2)
    Qc[-1] *= settings.terminal_weight
    Rc = np.full(Np, settings.r_torque / TORQUE_UNIT**2)
    return Qc, Rc


def design_mpc(dm: DiscreteRollModel, settings: MPCSettings) -> MPCDesign:
    """Build the prediction, the Hessian and the explicit unconstrained gain."""
    if abs(dm.Ts - settings.Ts) > 1e-12:
        raise DesignError(f"mpc.Ts: model discretised at {dm.Ts} s but settings ask {settings.Ts} s")
    Phi, gamma, G = prediction_matrices(dm, settings.Np)
    Qc, Rc = cost_weights(settings)
    H = G.T @ (Qc[:, None] * G) + np.diag(Rc)
    H = 0.5 * (H + H.T)
    try:
        chol = np.asarray(np.linalg.cholesky(H), dtype=float)
    except np.linalg.LinAlgError:
        raise DesignError("mpc: the Hessian H = GᵀQcG + Rc is not positive definite") from None
    GtQ = np.asarray(G.T * Qc, dtype=float)
    K_full = -_chol_solve(chol, GtQ)
    return MPCDesign(
        Np=settings.Np, Phi=Phi, gamma=gamma, G=G, Qc=Qc, Rc=Rc, H=H, K_full=K_full, k_first=K_full[0].copy()
    )


def _chol_solve(chol: FloatArray, rhs: FloatArray) -> FloatArray:
    y = np.linalg.solve(chol, rhs)
    return np.asarray(np.linalg.solve(chol.T, y), dtype=float)
