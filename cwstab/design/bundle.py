"""Everything the estimation-based MPC needs, designed from a model and settings in one call."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.design.mpc import MPCDesign, design_mpc
from cwstab.design.qp import QPData, build_qp
from cwstab.estimators.design import EstimatorDesign, design_estimator, gate_params
from cwstab.estimators.gains import ObserverDesign
from cwstab.estimators.imu.design import ImuEstimatorDesign, design_imu_estimator
from cwstab.estimators.registry import structure
from cwstab.model import AugmentedModel, DiscreteRollModel, RollModel
from cwstab.ranges import check_model_for_settings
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
    sensing : ImuEstimatorDesign or None
        The IMU estimator the controllers run instead of the angle observer (``[observer] sensors = "all"``);
        None: the paper's angle observer (``aug``, ``observer``, ``gate``).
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
    sensing: ImuEstimatorDesign | None = None

    @property
    def Ts(self) -> float:
        """Sample time, s."""
        return self.dm.Ts

    def fingerprint(self) -> str:
        """SHA-256 of every number the controllers run (gains, matrices, QP data, gate): equal designs, equal prints."""
        h = hashlib.sha256()
        arrays = [self.dm.A, self.dm.B0, self.dm.B1, self.aug.A, self.aug.B0, self.aug.B1, self.observer.L]
        arrays += [self.mpc.Phi, self.mpc.gamma, self.mpc.k_first, self.qp.Hn, self.qp.f_map, self.qp.Gn]
        if self.mpc.gamma_wind is not None:
            arrays.append(self.mpc.gamma_wind)
        if self.sensing is not None:
            arrays += [self.sensing.aug.A, self.sensing.aug.C, self.sensing.Q, self.sensing.R]
            arrays += [self.sensing.gains[k] for k in sorted(self.sensing.gains)]
        for a in arrays:
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        q = self.qp
        h.update(repr((self.dm.kd, self.dm.frac, self.tau_max, self.wind_alpha, self.gate)).encode())
        h.update(repr((q.tau_max, q.theta_max, q.rho, q.cost_scale)).encode())
        return h.hexdigest()

    @property
    def estimator(self) -> EstimatorDesign:
        """The estimator part of the design (what :class:`cwstab.estimators.observer.DisturbanceObserver` runs)."""
        return EstimatorDesign(
            dm=self.dm, aug=self.aug, observer=self.observer, wind_alpha=self.wind_alpha, gate=self.gate
        )


def design_estimation_mpc(model: RollModel, settings: Settings) -> EstimationMPCDesign:
    """Discretise ``model`` and design observer, MPC and QP from ``settings``.

    Raises
    ------
    ModelError
        The model has no delay, is not observable, or lies outside the ranges of cwstab.ranges.
    DesignError
        Invalid poles, Q, R or an MPC that cannot be built.
    """
    check_model_for_settings(model, settings)
    est = design_estimator(model, settings, settings.mpc.Ts)
    wind = structure(settings.observer.disturbance).horizon(est.aug, est.dm.kd + settings.mpc.Np)
    mpc = design_mpc(est.dm, settings.mpc, wind)
    qp = build_qp(mpc, settings.mpc, settings.wing.tau_max_Nm)
    return EstimationMPCDesign(
        model=model,
        dm=est.dm,
        aug=est.aug,
        observer=est.observer,
        mpc=mpc,
        qp=qp,
        tau_max=settings.wing.tau_max_Nm,
        wind_alpha=est.wind_alpha,
        settings_digest=settings.digest(),
        gate=est.gate,
        sensing=design_imu_estimator(model, settings, settings.mpc.Ts) if settings.observer.sensors == "all" else None,
    )


__all__ = ["EstimationMPCDesign", "design_estimation_mpc", "gate_params"]
