"""A persistent torque rate: ``τw(k+1) = τw + Ts·ṙ``, ``ṙ(k+1) = β ṙ``, observer states (θ, θ', τw, ṙ)."""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.validate import FloatArray


def rate_beta(Ts: float, obs: ObserverSettings) -> float:
    """β = exp(−Ts/rate_tau_s) per sample (``Ts`` and ``obs.rate_tau_s`` in s)."""
    return math.exp(-Ts / obs.rate_tau_s)


def wind_rows(Ts: float, obs: ObserverSettings) -> FloatArray:
    """``[[1, Ts], [0, β]]`` on (τw N·m, ṙ N·m/s)."""
    return np.array([[1.0, Ts], [0.0, rate_beta(Ts, obs)]])


SPEC = DisturbanceStructure(
    name="ramp",
    description="a persistent rate: τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ (4 observer states; observer.rate_tau_s)",
    n_states=4,
    wind_rows=wind_rows,
    rate_beta=rate_beta,
    has_rate=True,
    state_text=(
        "State (θ, θ', τw, ṙ): τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ; the MPC prediction adds γ_r ṙ̂ (docs/control.md)."
    ),
)
