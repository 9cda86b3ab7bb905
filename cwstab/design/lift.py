"""The plant between the control samples, for a loop whose estimator reads an IMU ``r`` times per control period.

With the command held over each control period (and the wind torque held at its control-sample value, as the
control-rate plant has it), the plant state ``r`` IMU samples into period k is affine in what the control-rate
realisation already carries::

    x(t_k + i·Ts/r) = E_i x(t_k) + Σ_j V_{i,j} τm(k−j) + F_i τw(k),     i = 0 … r−1

(``j = 0``: the command of this sample, when the delay is shorter than a period). :func:`plant_lift` computes
``E, V, F`` of every plant of a :class:`~cwstab.design.loop.PlantBatch` from its physical parameters by
stepping its exact ZOH discretisation at ``Ts/r`` (fractional delay included); :func:`lifted_outputs` gives
the rows the plant realisation outputs as ``theta@i`` and ``rate@i`` (rad, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cwstab.errors import DesignError
from cwstab.validate import FloatArray


@dataclass(frozen=True, eq=False)
class PlantLift:
    """The intersample maps of N plants (module docstring).

    Attributes
    ----------
    ratio : int
        IMU samples per control period, r.
    E : (N, r, 2, 2) array
    V : (N, r, n + 1, 2) array
        ``V[:, i, j]``: the state at sample i per N·m of the command sent j control samples ago.
    F : (N, r, 2) array
        Per N·m of wind torque.
    """

    ratio: int
    E: FloatArray
    V: FloatArray
    F: FloatArray


def plant_lift(A: FloatArray, W: FloatArray, Bw: FloatArray, ratio: int, n: int) -> PlantLift:
    """The maps of N plants from their exact discretisation at the IMU time ``Ts/ratio``, a buffer of ``n``.

    ``A`` (N, 2, 2), ``W`` (N, nf + 1, 2) (tap m on the command m IMU samples ago) and ``Bw`` (N, 2) are
    :func:`cwstab.design.loop.discretize_batch`'s at ``Ts/ratio``.

    Raises
    ------
    DesignError
        A command older than the buffer would act within a period (cannot happen for a buffer sized by the
        control-rate taps).
    """
    N, nf = A.shape[0], W.shape[1] - 1
    E = np.zeros((N, ratio, 2, 2))
    V = np.zeros((N, ratio, n + 1, 2))
    F = np.zeros((N, ratio, 2))
    e = np.broadcast_to(np.eye(2), (N, 2, 2)).copy()
    v = np.zeros((N, n + 1, 2))
    f = np.zeros((N, 2))
    for i in range(ratio):
        E[:, i], V[:, i], F[:, i] = e, v, f
        e = A @ e
        v = np.einsum("nab,njb->nja", A, v)
        for m in range(nf + 1):  # the fast tap m acts on u_f(i − m) = τm(k − ⌈(m − i)/r⌉)
            j = math.ceil((m - i) / ratio)
            if j > n:
                raise DesignError(f"lift: a command {j} samples old acts within the period; the buffer holds {n}")
            v[:, j] += W[:, m]
        f = np.einsum("nab,nb->na", A, f) + Bw
    return PlantLift(ratio, E, V, F)


def lift_names(ratio: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The loop signals ``theta@0 … theta@r-1`` and ``rate@0 … rate@r-1``."""
    return tuple(f"theta@{i}" for i in range(ratio)), tuple(f"rate@{i}" for i in range(ratio))


def lift_ratio(inputs: tuple[str, ...]) -> int:
    """The IMU samples per period a realisation reads (``theta@i``/``rate@i`` inputs), 1 when it reads none."""
    idx = [int(name.split("@", 1)[1]) for name in inputs if name.startswith(("theta@", "rate@"))]
    return max(idx) + 1 if idx else 1


def lifted_outputs(lift: PlantLift, n: int, gain: FloatArray | float) -> tuple[FloatArray, FloatArray]:
    """``(C, D)`` rows of ``theta@i`` then ``rate@i`` on the plant state ``(θ, θ', τm(k−1) … τm(k−n))`` and the
    inputs ``(tau_m, tau_w, imu_noise)``, batched (N, 2r, ·); ``gain`` multiplies the plant input."""
    N, r = lift.E.shape[0], lift.ratio
    g = np.broadcast_to(np.asarray(gain, dtype=float), (N,))[:, None, None]
    C = np.zeros((N, 2 * r, 2 + n))
    D = np.zeros((N, 2 * r, 3))
    for row in range(2):  # θ, then θ'
        rows = slice(row * r, (row + 1) * r)
        C[:, rows, :2] = lift.E[:, :, row, :]
        C[:, rows, 2:] = g * lift.V[:, :, 1:, row]
        D[:, rows, 0] = g[:, :, 0] * lift.V[:, :, 0, row]
        D[:, rows, 1] = lift.F[:, :, row]
    D[:, :r, 2] = 1.0  # the reading noise on every angle sample (the same signal: a bound, not a spectrum)
    return C, D
