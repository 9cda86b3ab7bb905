"""What a wind-torque structure declares about itself: :class:`DisturbanceStructure` (one per structure folder).

The rest of the house asks a structure's spec instead of matching its name: the estimator design builds the
augmented model with :meth:`DisturbanceStructure.augment` and the MPC's rate term with
:attr:`DisturbanceStructure.rate_beta`; the design review, design.json and the tuner ask
:func:`cwstab.estimators.registry.structure_of` (by the number of observer states) or
:func:`cwstab.estimators.registry.structure` (by the configured name).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.model import AugmentedModel, DiscreteRollModel
from cwstab.validate import FloatArray


@dataclass(frozen=True)
class DisturbanceStructure:
    """One registered wind-torque structure (``[observer] disturbance``; :data:`cwstab.estimators.registry.STRUCTURES`).

    Attributes
    ----------
    name : str
        Identifier (``[observer] disturbance``, design.json's ``observer.disturbance``).
    description : str
        One line for help texts (equal to :data:`cwstab.registry.DISTURBANCE_MODELS`' entry; a test checks).
    n_states : int
        Observer states: (θ, θ') and the wind states (τw[, ṙ]).
    wind_rows : callable
        ``(Ts s, ObserverSettings) -> (n_states − 2, n_states − 2) array``: the wind states' own transition
        (the first wind state is τw, which enters θ' through ``Bw``).
    rate_beta : callable
        ``(Ts s, ObserverSettings) -> float or None``: β of a persistent torque rate (the MPC prediction's
        ``γ_r``), None when the structure has no rate state.
    has_rate : bool
        Whether it carries the torque rate ṙ (its ``rate_tau_s`` is stored and tuned).
    state_text : str
        The review's line on its state and prediction ("" : none).
    """

    name: str
    description: str
    n_states: int
    wind_rows: Callable[[float, ObserverSettings], FloatArray]
    rate_beta: Callable[[float, ObserverSettings], float | None]
    has_rate: bool = False
    state_text: str = ""

    def augment(self, dm: DiscreteRollModel, obs: ObserverSettings | None = None) -> AugmentedModel:
        """The wind-augmented model ``x_a = (θ, θ', wind states)`` of ``dm`` with this structure's wind rows."""
        n = self.n_states
        Aa = np.zeros((n, n))
        Aa[:2, :2] = dm.A
        Aa[:2, 2] = dm.Bw
        Aa[2:, 2:] = self.wind_rows(dm.Ts, obs if obs is not None else ObserverSettings())
        pad = np.zeros(n - 2)
        Ca = np.zeros((1, n))
        Ca[0, 0] = 1.0
        return AugmentedModel(Aa, np.r_[dm.B0, pad], np.r_[dm.B1, pad], Ca)

    def rate_tau_s(self, obs: ObserverSettings) -> float | None:
        """The rate persistence of ``obs`` (s) when this structure has a rate state, else None."""
        return obs.rate_tau_s if self.has_rate else None

    def describe(self, n_states: int, rate_tau_s: float | None) -> str:
        """``"<name> wind model, n states[, rate persistence … s]"`` (the design review's words)."""
        text = f"{self.name} wind model, {n_states} states"
        return text if rate_tau_s is None or not self.has_rate else f"{text}, rate persistence {rate_tau_s:g} s"
