"""Parameter uncertainty and residual tests.

- Covariance from the Jacobian at the optimum, scaled by the residual variance
  ``s² = RSS / (N − p)``: ``cov = s² (JᵀJ)⁺`` (pseudo-inverse: a nuisance direction that the data
  cannot resolve, e.g. initial angle vs offset of an integrating axis, does not poison the rest).
- Residual tests (Ljung's): autocorrelation of the residuals at lags 1..M and their
  cross-correlation with the input at lags 0..M, against the 99 % bound ``2.576/√N`` per lag, and
  as a portmanteau statistic against the 99 % χ² quantile: ``N Σ ρ²`` for whiteness, ``N rᵀ P⁻¹ r``
  (P the input's autocorrelation matrix) for independence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.linalg import toeplitz

from cwstab.validate import FloatArray

Z99 = float(stats.norm.ppf(0.995))


@dataclass(frozen=True)
class CorrTest:
    """One correlation test of the residuals.

    Attributes
    ----------
    kind : str
        ``"whiteness"`` (autocorrelation) or ``"independence"`` (cross-correlation with the input).
    lags : int
        Number of lags tested.
    max_abs : float
        Largest absolute normalised correlation over the lags.
    bound99 : float
        99 % bound per lag, ``2.576/√N``.
    outside : int
        Lags outside the bound.
    stat, threshold : float
        Portmanteau statistic ``N Σ ρ²`` and its 99 % χ² threshold.
    passed : bool
        ``stat <= threshold``.
    """

    kind: str
    lags: int
    max_abs: float
    bound99: float
    outside: int
    stat: float
    threshold: float
    passed: bool


def _xcorr(a: FloatArray, b: FloatArray, lags: range) -> FloatArray:
    a = a - a.mean()
    b = b - b.mean()
    den = float(np.sqrt((a @ a) * (b @ b)))
    n = a.size
    # elementwise products, not BLAS dot: no thread start-up per lag on a busy machine
    return np.array([float(np.sum(a[k:] * b[: n - k])) / den if den > 0 else 0.0 for k in lags])


def corr_test(e: FloatArray, u: FloatArray | None = None, lags: int = 25) -> CorrTest:
    """Whiteness (``u is None``) or input-independence test of residuals ``e``."""
    n = e.size
    lags = max(1, min(lags, n // 4))
    if u is None:
        rho = _xcorr(e, e, range(1, lags + 1))
        kind, dof = "whiteness", lags
        stat = float(n * np.sum(rho**2))
    else:
        rho = _xcorr(e, u, range(lags + 1))
        kind, dof = "independence", lags + 1
        # Ljung's statistic N rᵀ P⁻¹ r with P the input's autocorrelation (Toeplitz): the lags of a
        # coloured input (steps, PRBS) are correlated, so the plain sum of squares would over-reject
        ru = _xcorr(u, u, range(lags + 1))
        P = toeplitz(ru)
        stat = float(n * rho @ np.linalg.pinv(P, rcond=1e-6, hermitian=True) @ rho)
        dof = min(dof, int(np.linalg.matrix_rank(P, tol=1e-6)))
    bound = Z99 / np.sqrt(n)
    thr = float(stats.chi2.ppf(0.99, dof))
    return CorrTest(
        kind=kind,
        lags=lags,
        max_abs=float(np.max(np.abs(rho))),
        bound99=float(bound),
        outside=int(np.sum(np.abs(rho) > bound)),
        stat=stat,
        threshold=thr,
        passed=stat <= thr,
    )


def covariance(jac: FloatArray, resid_weighted: FloatArray) -> tuple[FloatArray, float]:
    """``s² (JᵀJ)⁺`` and ``s²`` for the optimiser's vector."""
    n, p = jac.shape
    s2 = float(resid_weighted @ resid_weighted) / max(n - p, 1)
    return s2 * np.linalg.pinv(jac.T @ jac), s2


def nrmse_fit(y: FloatArray, yhat: FloatArray) -> float:
    """NRMSE fit in percent: ``100 (1 − ‖y − ŷ‖ / ‖y − mean y‖)``."""
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        return float("nan")
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)
