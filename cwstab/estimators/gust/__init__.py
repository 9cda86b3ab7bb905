"""A mean wind plus a decaying gust: ``τw = τ̄ + τg``, ``τ̄(k+1) = τ̄``, ``τg(k+1) = φ τg``, ``φ = exp(−Ts/τ_gust)``.

The observer runs it in the coordinates the structures share (:mod:`cwstab.estimators.spec`: the first wind state
is the torque itself), ``(θ, θ', τw, τg)`` with ``τ̄ = τw − τg``::

    τw(k+1) = τ̄ + φ τg = τw − (1 − φ) τg,     τg(k+1) = φ τg

— the same model, a change of coordinates. The MPC predicts the torque ``τw(k+j) = τw − (1 − φʲ) τg`` over its
horizon (the powers of the wind block, :func:`cwstab.estimators.spec.power_rows`): a gust the observer has seen
is expected to die away, where the constant model holds it and the ramp extrapolates its rise.

Observability from θ alone: τw enters θ' through ``Bw``; τg only through ``−(1 − φ)`` on τw. The observability
matrix of (A_a, C_a) has full rank iff ``φ ≠ 1`` (τ̄ and τg are told apart only by the gust's decay), and its
smallest singular value shrinks like ``(1 − φ)`` as ``τ_gust → ∞``; :func:`observability_margin` gives it
(tests/test_family_gust.py checks the default design is observable and its gains well-conditioned).

Its setting ``[observer] gust_tau_s`` (s; default 2 T, 1 s on the wing, declared with its registry line).
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.estimators.spec import Derived, DisturbanceStructure, WindState
from cwstab.model import AugmentedModel
from cwstab.validate import FloatArray


def gust_phi(Ts: float, obs: ObserverSettings) -> float:
    """φ = exp(−Ts/gust_tau_s) per sample (``Ts`` and ``obs``'s ``gust_tau_s`` in s)."""
    return math.exp(-Ts / obs.param("gust_tau_s"))


def wind_rows(Ts: float, obs: ObserverSettings) -> FloatArray:
    """``[[1, −(1 − φ)], [0, φ]]`` on (τw N·m, τg N·m)."""
    phi = gust_phi(Ts, obs)
    return np.array([[1.0, -(1.0 - phi)], [0.0, phi]])


def recognise(Aw: FloatArray) -> bool:
    """The gust's wind block: ``[[1, −(1 − φ)], [0, φ]]`` (its off-diagonal negative, unlike the ramp's Ts)."""
    return bool(Aw.shape == (2, 2) and Aw[0, 0] == 1.0 and Aw[1, 0] == 0.0 and Aw[0, 1] == -(1.0 - Aw[1, 1]))


def observability_margin(aug: AugmentedModel) -> float:
    """Smallest over largest singular value of the observability matrix, θ and θ' columns scaled by their norms and
    both torque columns (τw, τg: the same unit, N·m) by τw's (0: unobservable; ``∝ 1 − φ`` as ``φ → 1``)."""
    O = aug.observability_matrix()
    norms = np.linalg.norm(O, axis=0)
    norms[3] = norms[2]  # τg in τw's unit: the verdict is about N·m of mean wind against N·m of gust
    s = np.linalg.svd(O / np.maximum(norms, 1e-300), compute_uv=False)
    return float(s[-1] / s[0])


SPEC = DisturbanceStructure(
    name="gust",
    description="a mean wind plus a decaying gust: τw = τ̄ + τg, τg(k+1) = φ τg (4 states; observer.gust_tau_s)",
    n_states=4,
    wind_rows=wind_rows,
    states=(WindState("gust", "N*m", "N*m/rad", "the estimated gust torque (decaying with phi)"),),
    params=("gust_tau_s",),
    derived=(Derived("gust_phi", "- per sample (gust(k+1) = phi gust(k))", 1, 1, "gust decay phi = {} per sample"),),
    recognise=recognise,
    state_text=(
        "State (θ, θ', τw, τg), τw = τ̄ + τg: τw(k+1) = τw − (1 − φ) τg, τg(k+1) = φ τg; the MPC prediction "
        "adds the gust's decay Γ_w τ̂g (docs/control.md)."
    ),
)
