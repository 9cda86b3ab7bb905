"""Everything a disturbance observer needs at run time, designed from a model and settings in one call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.estimators.gains import ObserverDesign, design_observer
from cwstab.estimators.registry import structure
from cwstab.model import AugmentedModel, DiscreteRollModel, RollModel
from cwstab.safety import GateParams


@dataclass(frozen=True, eq=False)
class EstimatorDesign:
    """The discrete model, observer gain, wind filter and sensor gate of one estimator.

    Attributes
    ----------
    dm : DiscreteRollModel
        The design model's ZOH discretisation at the estimator's sample time (delay ``kd``, buffer).
    aug : AugmentedModel
        The wind-augmented model (θ, θ', τw[, ṙ]) the observer runs on.
    observer : ObserverDesign
        Observer gain and error eigenvalues.
    wind_alpha : float
        Coefficient of the wind-estimate low-pass ``τf ← τf + α (τ̂w − τf)``; 1 means no filter.
    gate : GateParams
        The sensor gate's numbers (cwstab.safety).
    """

    dm: DiscreteRollModel
    aug: AugmentedModel
    observer: ObserverDesign
    wind_alpha: float
    gate: GateParams

    @property
    def Ts(self) -> float:
        """Sample time, s."""
        return self.dm.Ts


def wind_alpha(settings: Settings, Ts: float) -> float:
    """Low-pass coefficient of the fed-forward wind estimate at sample time ``Ts`` (s)."""
    tf = settings.observer.wind_filter_tau_s
    return Ts / (tf + Ts) if tf > 0 else 1.0


def gate_params(settings: Settings, Ts: float) -> GateParams:
    """The sensor gate of a controller at sample time ``Ts`` (s) designed with ``settings``."""
    sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
    return GateParams.from_settings(settings.safety, sigma, Ts, settings.wing.tau_max_Nm)


def design_estimator(model: RollModel, settings: Settings, Ts: float) -> EstimatorDesign:
    """Discretise ``model`` at ``Ts`` (s) and design the observer of ``settings.observer``.

    Raises
    ------
    ModelError
        The model has no delay or is not observable.
    DesignError
        Invalid poles, Q or R.
    """
    dm = model.discretize(Ts)
    aug = structure(settings.observer.disturbance).augment(dm, settings.observer)
    return EstimatorDesign(
        dm=dm,
        aug=aug,
        observer=design_observer(aug, settings.observer),
        wind_alpha=wind_alpha(settings, Ts),
        gate=gate_params(settings, Ts),
    )
