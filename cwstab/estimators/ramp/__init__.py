"""A persistent torque rate: ``τw(k+1) = τw + Ts·ṙ``, ``ṙ(k+1) = β ṙ``, observer states (θ, θ', τw, ṙ).

Its setting ``[observer] rate_tau_s`` (s) is declared with its line of :data:`cwstab.registry.DISTURBANCE_MODELS`.
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.estimators.spec import Derived, DisturbanceStructure, WindState
from cwstab.validate import FloatArray


def rate_beta(Ts: float, obs: ObserverSettings) -> float:
    """β = exp(−Ts/rate_tau_s) per sample (``Ts`` and ``obs.rate_tau_s`` in s)."""
    return math.exp(-Ts / obs.rate_tau_s)


def wind_rows(Ts: float, obs: ObserverSettings) -> FloatArray:
    """``[[1, Ts], [0, β]]`` on (τw N·m, ṙ N·m/s)."""
    return np.array([[1.0, Ts], [0.0, rate_beta(Ts, obs)]])


def torque_rows(Aw: FloatArray, n: int) -> FloatArray:
    """``c_j = Ts (1 + β + … + β^(j−1))`` (j = 0 … n−1), the closed form of ``e₁ᵀ A_wʲ e₂``, as an ``(n, 1)`` column."""
    Ts, beta = float(Aw[0, 1]), float(Aw[1, 1])
    c: FloatArray = Ts * np.concatenate([[0.0], np.cumsum(beta ** np.arange(n - 1))])
    return c[:, None]


def recognise(Aw: FloatArray) -> bool:
    """The ramp's wind block: ``[[1, Ts > 0], [0, β]]``."""
    return bool(Aw.shape == (2, 2) and Aw[0, 0] == 1.0 and Aw[1, 0] == 0.0 and Aw[0, 1] > 0.0)


SPEC = DisturbanceStructure(
    name="ramp",
    description="a persistent rate: τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ (4 observer states; observer.rate_tau_s)",
    n_states=4,
    wind_rows=wind_rows,
    states=(WindState("rate", "N*m/s", "N*m/(rad*s)", "the estimated torque rate"),),
    params=("rate_tau_s",),
    derived=(
        Derived("rate_beta", "- per sample (rate(k+1) = beta rate(k))", 1, 1, "rate persistence beta = {} per sample"),
    ),
    torque_rows=torque_rows,
    recognise=recognise,
    state_text=(
        "State (θ, θ', τw, ṙ): τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ; the MPC prediction adds γ_r ṙ̂ (docs/control.md)."
    ),
)
