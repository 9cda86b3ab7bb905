"""The IMU estimator's linear part as a realisation (python-control's conventions, :mod:`cwstab.realisation`).

At one IMU sample per control period (``ratio = 1``) the estimator is the predictor
``x̂⁺ = (A − L C) x̂ + L y + B0 τm(k−kd) + B1 τm(k−kd−1)`` with every channel accepted, and the wind filter
``τf⁺ = (1 − α) τf + α τ̂w``, exactly as :func:`cwstab.estimators.observer.observer_realisation` with a vector
reading. In the linear loop both IMUs see the one motion, so the inputs are the kinds, not the channels:
``theta`` (every angle channel's column of L summed) and ``rate`` (every rate channel's); a gyro bias is a
sensor offset outside the loop. A faster IMU (``ratio > 1``) makes the loop periodic: its lifted realisation
is not built yet, and asking for it is a :class:`~cwstab.errors.DesignError` (the review says so).
"""

from __future__ import annotations

import numpy as np

from cwstab.errors import DesignError
from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.realisation import Realisation, command

KIND_INPUTS = {"angle": "theta", "rate": "rate"}
"""The loop signal each channel kind reads (outputs of :func:`cwstab.design.loop.plant_realisation`)."""


def imu_realisation(design: ImuEstimatorDesign) -> Realisation:
    """States ``x_hat[0..n-1]``, ``tau_f``; inputs ``theta`` [, ``rate``], the commands it uses; outputs the states.

    Raises
    ------
    DesignError
        ``ratio > 1`` (the multi-rate loop's lifted realisation is not built yet).
    """
    if design.ratio != 1:
        raise DesignError(
            f"sensors.imu: the IMU estimator at {design.ratio} samples per control period makes the loop periodic; "
            "its lifted realisation (eigenvalues, margins, the robustness grid) is not built yet — review it at "
            "the control rate (rate_hz = 1/mpc.Ts) or compare it by simulation (cwstab compare)"
        )
    aug, L, alpha = design.aug, design.observer.L, design.wind_alpha
    na, nb, kd = aug.n, design.dm.n_buffer, design.dm.kd
    kinds = [c.kind for c in design.channels]
    measured = [k for k in ("angle", "rate") if k in kinds]
    uses = [kd] + ([kd + 1] if nb > kd else [])
    inputs = (*(KIND_INPUTS[k] for k in measured), *(command(j) for j in uses))
    A = np.zeros((na + 1, na + 1))
    A[:na, :na] = aug.A - L @ aug.C
    a_f = np.zeros(na + 1)
    a_f[na] = 1.0 - alpha
    a_f[2] = alpha
    A[na] = a_f
    B = np.zeros((na + 1, len(inputs)))
    for col, k in enumerate(measured):
        B[:na, col] = L[:, [i for i, c in enumerate(kinds) if c == k]].sum(axis=1)
    nm = len(measured)
    B[:na, nm] = aug.B0
    if nb > kd:
        B[:na, nm + 1] = aug.B1
    xs = tuple(f"x_hat[{i}]" for i in range(na))
    C = np.vstack([np.eye(na, na + 1), a_f])
    return Realisation(A, B, C, np.zeros((na + 1, len(inputs))), inputs, (*xs, "tau_f"), (*xs, "tau_f"), design.Ts)
