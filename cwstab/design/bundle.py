"""Everything the estimation-based MPC needs, designed from a model and settings in one call."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.design.mpc import MPCDesign, design_mpc
from cwstab.design.observer import ObserverDesign, design_observer
from cwstab.design.qp import QPData, build_qp
from cwstab.model import AugmentedModel, DiscreteRollModel, RollModel
from cwstab.safety import GateParams


@dataclass(frozen=True, eq=False)
class EstimationMPCDesign:
    """The discrete model, observer, MPC gains and QP data of one design.

    Attributes
    ----------
    model : RollModel
        The design (controller) model.
    dm : DiscreteRollModel
        Its ZOH discretisation at the MPC sample time.
    aug : AugmentedModel
        The wind-augmented model the observer runs on.
    observer : ObserverDesign
        Observer gain and error eigenvalues.
    mpc : MPCDesign
        Prediction matrices and the explicit gain.
    qp : QPData
        Condensed scaled QP of the constrained MPC.
    tau_max : float
        Actuation limit, N·m.
    wind_alpha : float
        Coefficient of the wind-estimate low-pass ``τf ← τf + α (τ̂w − τf)``; 1 means no filter.
    settings_digest : str
        Hash of the settings the design came from.
    gate : GateParams
        The sensor gate's numbers (cwstab.safety).
    """

    model: RollModel
    dm: DiscreteRollModel
    aug: AugmentedModel
    observer: ObserverDesign
    mpc: MPCDesign
    qp: QPData
    tau_max: float
    wind_alpha: float
    settings_digest: str
    gate: GateParams

    @property
    def Ts(self) -> float:
        """Sample time, s."""
        return self.dm.Ts


def design_estimation_mpc(model: RollModel, settings: Settings) -> EstimationMPCDesign:
    """Discretise ``model`` and design observer, MPC and QP from ``settings``.

    Raises
    ------
    ModelError
        The model has no delay or is not observable.
    DesignError
        Invalid poles, Q, R or an MPC that cannot be built.
    """
    Ts = settings.mpc.Ts
    dm = model.discretize(Ts)
    aug = dm.augmented()
    observer = design_observer(aug, settings.observer)
    mpc = design_mpc(dm, settings.mpc)
    qp = build_qp(mpc, settings.mpc, settings.wing.tau_max_Nm)
    tf = settings.observer.wind_filter_tau_s
    alpha = Ts / (tf + Ts) if tf > 0 else 1.0
    return EstimationMPCDesign(
        model=model,
        dm=dm,
        aug=aug,
        observer=observer,
        mpc=mpc,
        qp=qp,
        tau_max=settings.wing.tau_max_Nm,
        wind_alpha=alpha,
        settings_digest=settings.digest(),
        gate=gate_params(settings, Ts),
    )


def gate_params(settings: Settings, Ts: float) -> GateParams:
    """The sensor gate of a controller at sample time ``Ts`` (s) designed with ``settings``."""
    sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
    return GateParams.from_settings(settings.safety, sigma, Ts, settings.wing.tau_max_Nm)
