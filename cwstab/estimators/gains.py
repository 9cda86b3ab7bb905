"""Observer gain design for the wind-torque estimator on x_a = (θ, θ', τw[, the structure's other wind states]).

Predictor form, as in the paper: ``x̂(k+1) = A_a x̂(k) + B_a τm(k−kd) + L (y(k) − C_a x̂(k))``.
``L`` is found by pole placement of ``A_a − L C_a`` or as the steady-state Kalman gain
``L = A_a P C_aᵀ (C_a P C_aᵀ + R)⁻¹`` with ``P`` from the discrete algebraic Riccati equation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from cwstab.config import ObserverSettings
from cwstab.errors import DesignError
from cwstab.model import AugmentedModel
from cwstab.registry import OBSERVERS, names
from cwstab.validate import FloatArray, check_choice, check_psd, check_scalar

ComplexArray = np.ndarray


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """A designed observer.

    Attributes
    ----------
    L : (n,) array
        Gain on the output error; units (1, 1/s, N·m/rad[, N·m/(rad·s)]); n = the structure's n_states.
    method : str
        ``"place"`` or ``"kalman"``.
    error_eigenvalues : (n,) complex array
        Eigenvalues of ``A_a − L C_a`` (the estimation-error dynamics).
    P : (n, n) array or None
        Steady-state prediction-error covariance for the Kalman design.
    """

    L: FloatArray
    method: str
    error_eigenvalues: np.ndarray
    P: FloatArray | None = None


def check_poles(poles: tuple[complex, ...] | list[complex], n: int = 3) -> np.ndarray:
    """Validate requested discrete observer poles: n of them, inside the unit disc, conjugate-closed."""
    p = np.asarray(poles, dtype=complex)
    if p.ndim != 1 or p.size != n:
        from cwstab.estimators.registry import STRUCTURES

        kinds = " or ".join(x.name for x in STRUCTURES if x.n_states == n)
        what = f" (one per observer state: the {kinds} wind model has {n})" if n > 3 and kinds else ""
        raise DesignError(f"observer.poles: expected {n} poles{what}, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise DesignError("observer.poles: expected finite values")
    if np.any(np.abs(p) >= 1.0):
        bad = p[np.abs(p) >= 1.0][0]
        raise DesignError(f"observer.poles: every pole must lie inside the unit disc, got {bad:.6g}")
    for z in p[np.abs(p.imag) > 0]:
        if not np.any(np.isclose(p, np.conj(z), rtol=0, atol=1e-12)):
            raise DesignError(f"observer.poles: complex pole {z:.6g} has no conjugate")
    return p


def place_observer(aug: AugmentedModel, poles: tuple[complex, ...] | list[complex]) -> ObserverDesign:
    """Observer gain placing the eigenvalues of ``A_a − L C_a`` at ``poles``."""
    aug.check_observable()
    p = check_poles(poles, aug.A.shape[0])
    # single output: the gain is unique and Ackermann's formula gives it directly. On the nominal wing it
    # matches the exact (rational-arithmetic) gain to 1e-14, where scipy's place_poles (YT, iterative on
    # the dual problem) was 1e-9 off (tests/reference/nominal_reference.py, tests/test_reference_values.py)
    L = _ackermann(aug, p)
    return ObserverDesign(L=L, method="place", error_eigenvalues=_eig(aug, L))


def _ackermann(aug: AugmentedModel, p: np.ndarray) -> FloatArray:
    """Ackermann's formula for the single-output observer ``L = φ(A) O⁻¹ eₙ`` (repeated poles included)."""
    n = aug.A.shape[0]
    coeffs = np.real(np.poly(p))
    phi = sum(c * np.linalg.matrix_power(aug.A, n - i) for i, c in enumerate(coeffs))
    O = aug.observability_matrix()
    e = np.zeros(n)
    e[-1] = 1.0
    return np.asarray(phi @ np.linalg.solve(O, e), dtype=float)


def kalman_observer(aug: AugmentedModel, Q: object, R: object) -> ObserverDesign:
    """Steady-state Kalman predictor gain from the DARE (process noise Q, measurement noise R)."""
    aug.check_observable()
    n = aug.A.shape[0]
    if n > 3 and np.ndim(np.asarray(Q, dtype=object)) == 1 and len(np.asarray(Q, dtype=object)) != n:
        raise DesignError(
            f"observer.Q: expected {n} values, one per observer state (this wind model has {n}; units rad², "
            f"(rad/s)², (N·m)² and the wind states'), got {len(np.asarray(Q, dtype=object))}"
        )
    Qm = check_psd("observer.Q", Q, n, error=DesignError)
    r = check_scalar("observer.R", R, low=0.0, low_open=True, error=DesignError)
    Rm = np.array([[r]])
    try:
        P = scipy.linalg.solve_discrete_are(aug.A.T, aug.C.T, Qm, Rm)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"observer: the Kalman Riccati equation has no stabilising solution ({exc})") from None
    S = aug.C @ P @ aug.C.T + Rm
    L = (aug.A @ P @ aug.C.T / S[0, 0])[:, 0]
    return ObserverDesign(L=L, method="kalman", error_eigenvalues=_eig(aug, L), P=P)


OBSERVER_DESIGNS: dict[str, Callable[[AugmentedModel, ObserverSettings], ObserverDesign]] = {
    "place": lambda aug, s: place_observer(aug, s.poles),
    "kalman": lambda aug, s: kalman_observer(aug, s.Q, s.R),
}
"""The gain design of each method of :data:`cwstab.registry.OBSERVERS` (a test checks they match)."""


def design_observer(aug: AugmentedModel, settings: ObserverSettings) -> ObserverDesign:
    """Observer by the method named in ``settings`` (one of :data:`cwstab.registry.OBSERVERS`)."""
    return OBSERVER_DESIGNS[check_choice("observer.method", settings.method, names(OBSERVERS), error=DesignError)](
        aug, settings
    )


def dare_residual(aug: AugmentedModel, P: FloatArray, Q: FloatArray, R: float) -> float:
    """Relative residual of the filter DARE at ``P`` (for checks)."""
    A, C = aug.A, aug.C
    S = C @ P @ C.T + R
    rhs = A @ (P - P @ C.T @ C @ P / S[0, 0]) @ A.T + Q
    return float(np.linalg.norm(rhs - P) / np.linalg.norm(P))


def _eig(aug: AugmentedModel, L: FloatArray) -> np.ndarray:
    return np.sort_complex(np.linalg.eigvals(aug.A - np.outer(L, aug.C[0])))
