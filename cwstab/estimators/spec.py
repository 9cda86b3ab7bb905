"""What a wind-torque structure declares about itself: :class:`DisturbanceStructure` (one per structure folder).

The rest of the house asks a structure's spec instead of matching its name or its shape: the estimator design
builds the augmented model with :meth:`DisturbanceStructure.augment`; the MPC prediction takes the torque over
its horizon from :meth:`DisturbanceStructure.horizon` (rows of ``e₁ᵀ A_wʲ``, one ``γ`` column per wind state
after the torque); design.json writes and checks the wind states' names and units (:class:`WindState`), the
structure's own parameters (:attr:`DisturbanceStructure.params`, declared with its registry line) and its
derived entries (:attr:`DisturbanceStructure.derived`); the design review, design.json and the tuner ask
:func:`cwstab.estimators.registry.structure_of` (by the augmented model) or
:func:`cwstab.estimators.registry.structure` (by the configured name).

Contract: the wind states are ``(τw, w₁ … w_m)`` in coordinates whose first is the wind torque itself (it
enters θ' through ``Bw``; the observer's τ̂w is ``x̂[2]``, the one estimate fed forward), and the torque
persists under the structure's own rows (``e₁ᵀ A_wʲ e₁ = 1``: the prediction's ``γ τf`` term); the other
states carry how the torque moves over the horizon.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.errors import DesignError
from cwstab.model import AugmentedModel, DiscreteRollModel
from cwstab.registry import structure_params
from cwstab.validate import FloatArray


@dataclass(frozen=True)
class WindState:
    """One wind state after the torque (``x̂[3 + i]``): its name in design.json and the C comments, and its units.

    Attributes
    ----------
    name : str
        Short name: design.json's ``mpc.gamma_<name>`` is the prediction's column for it.
    unit : str
        Its unit, e.g. ``"N*m/s"``.
    gain_unit : str
        The unit of its observer gain ``L`` (per rad of innovation), e.g. ``"N*m/(rad*s)"``.
    text : str
        What it is, for design.json's unit line (``"the estimated torque rate"``).
    """

    name: str
    unit: str
    gain_unit: str
    text: str


@dataclass(frozen=True)
class Derived:
    """A number design.json stores next to the structure's parameters and checks against one entry of ``A_a``.

    Attributes
    ----------
    key : str
        ``observer.<key>`` in design.json.
    unit : str
        Its unit text.
    row, col : int
        The entry of the wind block ``A_w`` (``A_a[2 + row][2 + col]``) it must equal.
    words : str
        Its words in the C header's comment, a format with one ``{}`` for the value (``"beta = {} per sample"``).
    """

    key: str
    unit: str
    row: int
    col: int
    words: str = ""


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
        Observer states: (θ, θ') and the wind states (τw and ``states``).
    wind_rows : callable
        ``(Ts s, ObserverSettings) -> (n_states − 2, n_states − 2) array``: the wind states' own transition
        ``A_w`` (the first wind state is τw, which enters θ' through ``Bw``).
    states : tuple of WindState
        The wind states after τw (``n_states − 3`` of them).
    params : tuple of str
        The ``[observer]`` settings it reads (declared, with default, unit and range, on its
        :data:`cwstab.registry.DISTURBANCE_MODELS` line); stored in design.json and named in the review.
    derived : tuple of Derived
        Entries of ``A_w`` design.json also stores by name (and checks on reading).
    torque_rows : callable or None
        ``(A_w, n) -> (n, n_states − 3)``: row j is ``e₁ᵀ A_wʲ`` on the states after τw (the torque at k + j per
        unit of each); None: the powers of ``A_w`` (:func:`power_rows`). A structure with a closed form gives it
        here (the ramp's ``Ts Σ βᵐ``).
    recognise : callable or None
        ``A_w -> bool``: whether an augmented model's wind block is this structure's; needed only when another
        structure has the same number of states (:func:`cwstab.estimators.registry.structure_of`).
    state_text : str
        The review's line on its state and prediction ("" : none).
    """

    name: str
    description: str
    n_states: int
    wind_rows: Callable[[float, ObserverSettings], FloatArray]
    states: tuple[WindState, ...] = ()
    params: tuple[str, ...] = ()
    derived: tuple[Derived, ...] = ()
    torque_rows: Callable[[FloatArray, int], FloatArray] | None = None
    recognise: Callable[[FloatArray], bool] | None = None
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

    def horizon(self, aug: AugmentedModel, n: int) -> FloatArray | None:
        """``(n, n_states − 3)``: the wind torque at k + j (j = 0 … n−1) per unit of each state after τw; None: none.

        Raises DesignError when the torque does not persist under the structure's rows (``e₁ᵀ A_wʲ e₁ ≠ 1``: the
        prediction's ``γ τf`` term assumes it).
        """
        Aw = np.asarray(aug.A[2:, 2:], dtype=float)
        if Aw.shape[0] == 1:
            return None
        if Aw[0, 0] != 1.0 or np.any(Aw[1:, 0] != 0.0):
            raise DesignError(f"observer.disturbance: {self.name}: the torque state does not persist (A_w e1 != e1)")
        rows = power_rows if self.torque_rows is None else self.torque_rows
        return np.asarray(rows(Aw, n), dtype=float)

    def values(self, obs: ObserverSettings) -> tuple[tuple[str, float], ...]:
        """``(name, value)`` of each of its parameters in ``obs``."""
        return tuple((p, obs.param(p)) for p in self.params)

    def describe(self, n_states: int, values: tuple[tuple[str, float], ...] = ()) -> str:
        """``"<name> wind model, n states[, <label> <value> <unit> …]"`` (the design review's words)."""
        declared = {p.name: p for p in structure_params()}
        text = f"{self.name} wind model, {n_states} states"
        return "".join([text, *(f", {declared[k].label} {v:g} {declared[k].unit}" for k, v in values)])


def power_rows(Aw: FloatArray, n: int) -> FloatArray:
    """Rows ``e₁ᵀ A_wʲ`` (j = 0 … n−1) on the wind states after the torque: ``(n, m)``."""
    out = np.empty((n, Aw.shape[0] - 1))
    r = np.zeros(Aw.shape[0])
    r[0] = 1.0
    for j in range(n):
        out[j] = r[1:]
        r = r @ Aw
    return out
