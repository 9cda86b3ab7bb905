"""The IMU estimator's linear part as a realisation (python-control's conventions, :mod:`cwstab.realisation`).

At one IMU sample per control period (``ratio = 1``) the estimator is the predictor
``x̂⁺ = (A − L C) x̂ + L y + B0 τm(k−kd) + B1 τm(k−kd−1)`` with every channel accepted, and the wind filter
``τf⁺ = (1 − α) τf + α τ̂w``, exactly as :func:`cwstab.estimators.observer.observer_realisation` with a vector
reading. In the linear loop both IMUs see the one motion, so the inputs are the kinds, not the channels:
``theta`` (every angle channel's column of L summed) and ``rate`` (every rate channel's); a gyro bias is a
sensor offset outside the loop. A faster IMU (``ratio > 1``) makes the loop periodic; at the control samples
it is the lifted realisation below, reading the plant between the samples (:mod:`cwstab.design.lift`).
"""

from __future__ import annotations

import numpy as np

from cwstab.estimators.imu.design import ImuEstimatorDesign
from cwstab.realisation import Realisation, command
from cwstab.validate import FloatArray

KIND_INPUTS = {"angle": "theta", "rate": "rate"}
"""The loop signal each channel kind reads (outputs of :func:`cwstab.design.loop.plant_realisation`)."""


def imu_realisation(design: ImuEstimatorDesign) -> Realisation:
    """States ``x_hat[0..n-1]``, ``tau_f``; inputs the samples it reads and the commands it uses; outputs the states.

    One IMU sample per period: inputs ``theta`` [, ``rate``]. More (``r``): the estimator's update over a period is
    the ``r`` fast steps composed, ``x̂(t_{k+1}) = Mʳ x̂ + Σ_i M^(r−1−i) (L y_i + B0_f τm(…) + B1_f τm(…))`` with
    ``M = A_f − L C``, reading ``theta@i``/``rate@i`` = the motion at ``t_k + i·Ts/r`` (i = 0 … r−1; the plant's
    lifted outputs, :mod:`cwstab.design.lift`) and the commands those fast steps act with.
    """
    aug, L, alpha = design.aug, design.observer.L, design.wind_alpha
    na, r = aug.n, design.ratio
    kinds = [c.kind for c in design.channels]
    measured = [k for k in ("angle", "rate") if k in kinds]
    Lk = {k: L[:, [i for i, c in enumerate(kinds) if c == k]].sum(axis=1) for k in measured}
    M = aug.A - L @ aug.C
    fast = design.dm_fast
    taps = [(fast.kd, aug.B0)] + ([(fast.kd + 1, aug.B1)] if fast.n_buffer > fast.kd else [])
    cmd_cols: dict[int, FloatArray] = {}
    sample_cols: list[tuple[str, FloatArray]] = []
    for i in range(r):
        P = np.linalg.matrix_power(M, r - 1 - i)
        for k in measured:
            name = KIND_INPUTS[k] if r == 1 else f"{KIND_INPUTS[k]}@{i}"
            sample_cols.append((name, P @ Lk[k]))
        for d, Bt in taps:  # fast step i acts with u_f(kr + i − d) = τm(k − ⌈(d − i)/r⌉)
            j = -((i - d) // r)
            cmd_cols[j] = cmd_cols.get(j, np.zeros(na)) + P @ Bt
    order = sorted(cmd_cols)
    # sample inputs grouped by kind (theta@0 … theta@r−1, then rate@…), as the plant lists its outputs
    by_kind = [c for k in measured for c in sample_cols if c[0].startswith(KIND_INPUTS[k])]
    inputs = (*(n for n, _ in by_kind), *(command(j) for j in order))
    A = np.zeros((na + 1, na + 1))
    A[:na, :na] = np.linalg.matrix_power(M, r)
    a_f = np.zeros(na + 1)
    a_f[na] = 1.0 - alpha
    a_f[2] = alpha
    A[na] = a_f
    B = np.zeros((na + 1, len(inputs)))
    for col, (_, v) in enumerate(by_kind):
        B[:na, col] = v
    for col, j in enumerate(order, start=len(by_kind)):
        B[:na, col] = cmd_cols[j]
    xs = tuple(f"x_hat[{i}]" for i in range(na))
    C = np.vstack([np.eye(na, na + 1), a_f])
    return Realisation(A, B, C, np.zeros((na + 1, len(inputs))), inputs, (*xs, "tau_f"), (*xs, "tau_f"), design.Ts)
