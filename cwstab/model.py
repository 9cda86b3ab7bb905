"""The roll model of the wing: ``J θ'' = −K θ − B θ' + τm(t − Td) + τw(t)``.

:class:`RollModel` holds the physical parameters; :meth:`RollModel.discretize` gives the exact
zero-order-hold model at a sample time ``Ts``. A delay that is not a multiple of ``Ts`` is handled
exactly: with ``Td = kd·Ts + f`` (``0 <= f < Ts``) the command sent at sample ``k − kd − 1`` still
acts during the first ``f`` seconds of the interval and the one sent at ``k − kd`` during the rest,
so ``x(k+1) = A x(k) + B0 τm(k−kd) + B1 τm(k−kd−1) + Bw τw(k)`` with ``B0 + B1 = Bw``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from cwstab.errors import ModelError
from cwstab.validate import FloatArray, check_scalar

NOMINAL_J = 6374.5
"""Nominal roll inertia of the 11 m wing, kg·m² (the paper, Section 4)."""
NOMINAL_K = 25489.0
"""Nominal roll stiffness, N·m/rad."""
NOMINAL_B = 3000.0
"""Nominal roll damping, N·m·s/rad."""
NOMINAL_TD = 1.0
"""Nominal input delay, s."""
J_RANGE = (1e-12, 1e12)
"""Accepted roll inertia, kg·m² (docs/ranges.md): any plant from a MEMS axis to a ship; what the numerics need
is checked on the ratios (ωn·Ts, (B/J)·Ts), not on J alone."""
K_MAX = 1e10
"""Largest accepted roll stiffness, N·m/rad."""
B_MAX = 1e10
"""Largest accepted roll damping, N·m·s/rad."""
TD_MAX = 60.0
"""Longest accepted input delay, s (the design also needs Td <= Np·Ts: cwstab.ranges)."""


@dataclass(frozen=True)
class RollModel:
    """Physical roll model of the wing.

    Parameters
    ----------
    J : float
        Roll inertia, kg·m² (> 0).
    K : float
        Roll stiffness, N·m/rad (>= 0).
    B : float
        Roll damping, N·m·s/rad (>= 0).
    Td : float or None
        Input (motor) delay, s (>= 0); ``None`` when it is unknown (e.g. could not be identified).
    Tm : float
        First-order motor lag time constant, s (>= 0; 0 = none). The design treats it as extra
        delay, ``Td + Tm`` (see :attr:`effective_delay` and ``docs/identify.md``).
    """

    J: float = NOMINAL_J
    K: float = NOMINAL_K
    B: float = NOMINAL_B
    Td: float | None = NOMINAL_TD
    Tm: float = 0.0

    def __post_init__(self) -> None:
        j_lo, j_hi = J_RANGE
        object.__setattr__(self, "J", check_scalar("J", self.J, low=j_lo, high=j_hi, error=ModelError))
        object.__setattr__(self, "K", check_scalar("K", self.K, low=0.0, high=K_MAX, error=ModelError))
        object.__setattr__(self, "B", check_scalar("B", self.B, low=0.0, high=B_MAX, error=ModelError))
        if self.Td is not None:
            object.__setattr__(self, "Td", check_scalar("Td", self.Td, low=0.0, high=TD_MAX, error=ModelError))
        object.__setattr__(self, "Tm", check_scalar("Tm", self.Tm, low=0.0, high=TD_MAX, error=ModelError))

    @classmethod
    def nominal(cls) -> RollModel:
        """The paper's nominal 11 m wing (J = 6374.5, K = 25489, B = 3000, Td = 1 s)."""
        return cls()

    @property
    def delay(self) -> float:
        """The input delay in s; raises :class:`ModelError` when it is unknown."""
        if self.Td is None:
            raise ModelError("Td: the model has no input delay (it was not identifiable); give one with --delay")
        return self.Td

    def with_delay(self, Td: float) -> RollModel:
        """A copy with the delay replaced."""
        return RollModel(self.J, self.K, self.B, Td, self.Tm)

    @property
    def effective_delay(self) -> float:
        """``Td + Tm``, s: the delay the design uses (a first-order lag behind a long delay acts as added delay)."""
        return self.delay + self.Tm

    def scaled(self, J: float = 1.0, K: float = 1.0, B: float = 1.0, dTd: float = 0.0) -> RollModel:
        """A copy with J, K, B multiplied by the factors and ``dTd`` seconds added to the delay."""
        return RollModel(self.J * J, self.K * K, self.B * B, self.delay + dTd, self.Tm)

    def continuous(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Continuous state space of x = (θ, θ'), input torque (N·m), output θ.

        Returns
        -------
        A : (2, 2) array
        Bc : (2,) array, rad/s² per N·m
        C : (1, 2) array
        """
        A = np.array([[0.0, 1.0], [-self.K / self.J, -self.B / self.J]])
        Bc = np.array([0.0, 1.0 / self.J])
        C = np.array([[1.0, 0.0]])
        return A, Bc, C

    def natural_frequency(self) -> float:
        """Undamped natural frequency sqrt(K/J), rad/s."""
        return math.sqrt(self.K / self.J)

    def discretize(self, Ts: float) -> DiscreteRollModel:
        """Exact zero-order-hold discretisation at ``Ts`` seconds, fractional delay included."""
        Ts = check_scalar("Ts", Ts, low=0.0, low_open=True, error=ModelError)
        Td = self.delay
        kd = math.floor(Td / Ts + 1e-9)
        frac = Td - kd * Ts
        if frac < 1e-9 * Ts:
            frac = 0.0
        A, Bc, _ = self.continuous()
        Ad, gamma_full = zoh(A, Bc, Ts)
        if frac == 0.0:
            B0, B1 = gamma_full, np.zeros(2)
        else:
            A_late, B0 = zoh(A, Bc, Ts - frac)
            B1 = A_late @ zoh(A, Bc, frac)[1]
        return DiscreteRollModel(
            model=self,
            Ts=Ts,
            kd=kd,
            frac=frac,
            A=Ad,
            B0=B0,
            B1=B1,
            Bw=gamma_full,
            C=np.array([[1.0, 0.0]]),
        )


def zoh(A: FloatArray, Bc: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """``(e^{A h}, ∫_0^h e^{A s} ds · Bc)`` by one matrix exponential of the augmented matrix."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = Bc
    E = scipy.linalg.expm(M * h)
    return E[:n, :n], E[:n, n].copy()


@dataclass(frozen=True, eq=False)
class DiscreteRollModel:
    """Discrete roll model at sample time ``Ts``.

    ``x(k+1) = A x(k) + B0 τm(k−kd) + B1 τm(k−kd−1) + Bw τw(k)``, ``y = C x``; ``x = (θ, θ')``
    in (rad, rad/s), torques in N·m. ``B1`` is zero when ``Td`` is a multiple of ``Ts``.
    """

    model: RollModel
    Ts: float
    kd: int
    frac: float
    A: FloatArray
    B0: FloatArray
    B1: FloatArray
    Bw: FloatArray
    C: FloatArray

    @property
    def n_buffer(self) -> int:
        """Number of past commands ``τm(k−1) … τm(k−n)`` the delay needs to be remembered."""
        return self.kd + (1 if self.frac > 0.0 else 0)

    def delay_chain(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Delay-free realisation ``z(k+1) = Az z + Bz τm(k) + Ez τw``, ``y = Cz z``.

        ``z = (θ, θ', τm(k−1), …, τm(k−n_buffer))``. With no delay ``z = x``.
        """
        nb = self.n_buffer
        nz = 2 + nb
        Az = np.zeros((nz, nz))
        Bz = np.zeros(nz)
        Az[:2, :2] = self.A
        # x(k+1) gets B0 from τm(k−kd) and B1 from τm(k−kd−1)
        for tap, Bt in ((self.kd, self.B0), (self.kd + 1, self.B1)):
            if tap == 0:
                Bz[:2] += Bt
            elif tap <= nb:
                Az[:2, 1 + tap] += Bt
        if nb > 0:
            Bz[2] = 1.0
            for i in range(1, nb):
                Az[2 + i, 1 + i] = 1.0
        Ez = np.zeros(nz)
        Ez[:2] = self.Bw
        Cz = np.zeros((1, nz))
        Cz[0, 0] = 1.0
        return Az, Bz, Ez, Cz


@dataclass(frozen=True, eq=False)
class AugmentedModel:
    """The model augmented with the wind states: ``x_a = (θ, θ', τw[, w₁ …])`` (cwstab.estimators.spec)."""

    A: FloatArray
    B0: FloatArray
    B1: FloatArray
    C: FloatArray

    @property
    def n(self) -> int:
        """Observer states (3 with the torque alone; the structure's ``n_states``)."""
        return int(self.A.shape[0])

    @property
    def rate_beta(self) -> float | None:
        """``A_a[3, 3]``: the persistence of the first wind state after the torque (the ramp's β), None without one.

        Only a reading aid (the tests of the ramp): the house asks the structure's spec, not this."""
        return float(self.A[3, 3]) if self.n > 3 else None

    def observability_matrix(self) -> FloatArray:
        """``[C; C A; …; C Aⁿ⁻¹]``."""
        rows = [self.C[0]]
        for _ in range(self.A.shape[0] - 1):
            rows.append(rows[-1] @ self.A)
        return np.array(rows)

    def check_observable(self, rcond: float = 1e-9) -> None:
        """Raise :class:`ModelError` if (A_a, C_a) is not observable (relative singular value < rcond)."""
        O = self.observability_matrix()
        # scale columns so that the physical units (rad vs N·m) do not decide the verdict
        O = O / np.maximum(np.linalg.norm(O, axis=0), 1e-300)
        s = np.linalg.svd(O, compute_uv=False)
        if s[-1] < rcond * s[0]:
            raise ModelError(
                "model: the augmented pair (A_a, C_a) is not observable from the roll angle "
                f"(relative singular value {s[-1] / s[0]:.2e}); the wind torque cannot be estimated"
            )
        # A mode hidden by the sampling (e.g. Ts = π/ω on an undamped mode) leaves only rounding noise in O,
        # which the column scaling above magnifies: also apply the PBH test on the balanced pair.
        Ab, T = scipy.linalg.matrix_balance(self.A, permute=False, separate=False)
        nA = float(np.linalg.norm(Ab, 2))
        Cb = self.C @ T
        Cb = Cb * (nA / float(np.linalg.norm(Cb)))
        eye = np.eye(Ab.shape[0])
        for lam in np.linalg.eigvals(Ab):
            smin = float(np.linalg.svd(np.vstack([Ab - lam * eye, Cb]), compute_uv=False)[-1])
            if smin < 1e-10 * nA:
                raise ModelError(
                    f"model: the augmented pair (A_a, C_a) is not observable from the roll angle: the mode at "
                    f"{complex(lam):.6g} is invisible at this sample time (PBH {smin / nA:.2e}); change mpc.Ts"
                )


def model_from_mapping(data: dict[str, Any], source: str) -> RollModel:
    """Build a RollModel from a ``[model]`` table (J, K, B required, Td and Tm optional)."""
    allowed = {"J", "K", "B", "Td", "Tm"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ModelError(f"{source}: unknown key [model].{unknown[0]} (expected J, K, B, Td, Tm)")
    for key in ("J", "K", "B"):
        if key not in data:
            raise ModelError(f"{source}: [model] has no {key}")
    try:
        return RollModel(J=data["J"], K=data["K"], B=data["B"], Td=data.get("Td"), Tm=data.get("Tm", 0.0))
    except ModelError as exc:
        raise ModelError(f"{source}: [model].{exc}") from None
