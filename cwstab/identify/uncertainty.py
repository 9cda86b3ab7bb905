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

import math
from collections.abc import Iterator, Sequence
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


def _per_log(jac: FloatArray, resid: FloatArray, segments: Sequence[int]) -> Iterator[tuple[FloatArray, FloatArray]]:
    """The Jacobian rows and residuals of each log in turn (``segments``: the logs' sample counts, in order)."""
    start = 0
    for n in segments:
        yield jac[start : start + n], resid[start : start + n]
        start += n


def hac_bandwidth(e: FloatArray) -> int:
    """Bartlett-kernel bandwidth (lags) from the residuals' lag-one correlation ρ: Andrews' (1991) AR(1) plug-in
    ``1.1447 (α n)^{1/3}``, ``α = 4ρ² / ((1 − ρ)² (1 + ρ)²)``, between 1 and n/4."""
    n = e.size
    x = e - e.mean()
    den = float(x @ x)
    rho = float(x[1:] @ x[:-1]) / den if den > 0 else 0.0
    rho = min(max(rho, -0.999), 0.999)
    alpha = 4.0 * rho * rho / ((1.0 - rho) ** 2 * (1.0 + rho) ** 2)
    return int(min(max(1, math.ceil(1.1447 * (alpha * n) ** (1.0 / 3.0))), max(1, n // 4)))


def hac_covariance(
    jac: FloatArray, resid_weighted: FloatArray, segments: Sequence[int]
) -> tuple[FloatArray, list[int]]:
    """Newey–West (Bartlett-kernel HAC) sandwich covariance of a least-squares estimate with correlated residuals.

    ``cov = (JᵀJ)⁺ S (JᵀJ)⁺`` with ``S = Σ_logs Σ_{|l| ≤ L} (1 − |l|/(L + 1)) Σ_t g_t g_{t+l}ᵀ``, ``g_t = J_t r_t``
    the per-sample scores of each log (``segments`` rows each, in order; logs are independent of each other) and
    ``L`` per log from :func:`hac_bandwidth`, after prewhitening the scores with the residuals' AR(1) coefficient
    ρ (capped at 0.97) and recolouring by ``1/(1 − ρ)²`` (D. W. K. Andrews and J. C. Monahan, Econometrica 60
    (1992) 953–966). Reference: W. K. Newey and K. D. West, "A simple, positive
    semi-definite, heteroskedasticity and autocorrelation consistent covariance matrix", Econometrica 55 (1987)
    703–708; the output-error form is L. Ljung, *System Identification* (2nd ed., 1999), §9.3 (the asymptotic
    covariance of a prediction-error estimate under model error). The lag sums are FFT cross-correlations.
    Returns the covariance and the bandwidth of each log.
    """
    p = jac.shape[1]
    S = np.zeros((p, p))
    bands = []
    for J, r in _per_log(jac, resid_weighted, segments):
        n = r.size
        if n == 0:
            bands.append(0)
            continue
        # prewhitening (Andrews & Monahan 1992) with the residuals' AR(1) coefficient: the kernel sum of the
        # whitened scores, recoloured by 1/(1 − ρ)², is far less biased for persistent residuals than Bartlett alone
        x = r - r.mean()
        den = float(x @ x)
        rho = min(max(float(x[1:] @ x[:-1]) / den if den > 0 else 0.0, -0.97), 0.97)
        g0 = J * r[:, None]
        g = g0[1:] - rho * g0[:-1] if n > 1 else g0
        L = hac_bandwidth(r[1:] - rho * r[:-1]) if n > 2 else 1
        bands.append(L)
        nfft = 1 << math.ceil(math.log2(2 * g.shape[0]))
        G = np.fft.rfft(g, nfft, axis=0)
        w = np.zeros(nfft)
        lags = np.arange(L + 1)
        w[: L + 1] = 1.0 - lags / (L + 1.0)
        w[nfft - L :] = w[1 : L + 1][::-1]
        # Σ_l w(l) Σ_t g_i(t) g_j(t + l) = Σ_f conj(G_i) G_j W(f) / nfft with W the kernel's transform (real, even)
        W = np.fft.rfft(w).real
        full = np.ones(G.shape[0])
        full[1:-1] = 2.0  # the one-sided spectrum counts the negative frequencies once
        X = np.einsum("fi,fj,f->ij", np.conj(G), G, W * full).real / nfft
        S += 0.5 * (X + X.T) / (1.0 - rho) ** 2
    A = np.linalg.pinv(jac.T @ jac)
    cov = A @ S @ A
    return 0.5 * (cov + cov.T), bands


AR_MAX_ORDER = 20
"""Highest order of the residuals' autoregressive model (chosen by AIC) in :func:`ar_covariance`."""


def ar_model(e: FloatArray, max_order: int = AR_MAX_ORDER) -> tuple[FloatArray, float]:
    """AR model ``A(q) e = w`` of the residuals by Yule–Walker, order by AIC; returns ``([1, a1, …], var(w))``."""
    from scipy.linalg import solve_toeplitz

    n = e.size
    x = e - e.mean()
    pmax = max(1, min(max_order, n // 10))
    nfft = 1 << math.ceil(math.log2(2 * n))
    X = np.fft.rfft(x, nfft)
    acf = np.fft.irfft(X * np.conj(X), nfft)[: pmax + 1] / n
    if acf[0] <= 0:
        return np.array([1.0]), 0.0
    best = (n * math.log(acf[0]), np.array([1.0]), float(acf[0]))
    for p in range(1, pmax + 1):
        phi = solve_toeplitz(acf[:p], acf[1 : p + 1])
        var = float(acf[0] - phi @ acf[1 : p + 1])
        if var <= 0:
            break
        aic = n * math.log(var) + 2 * p
        if aic < best[0]:
            best = (aic, np.concatenate(([1.0], -phi)), var)
    return best[1], best[2]


def ar_covariance(jac: FloatArray, resid_weighted: FloatArray, segments: Sequence[int]) -> tuple[FloatArray, list[int]]:
    """Covariance of an output-error estimate whose residuals are coloured: ``(JᵀJ)⁺ (Σ_logs JᵀΣJ) (JᵀJ)⁺`` with
    ``Σ = σ_w² H Hᵀ`` the covariance of the residuals' AR model ``H = 1/A(q)`` (order by AIC, per log).

    This is the standard prediction-error asymptotics of an output-error model under coloured disturbances
    (L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999, §9.3, eq. (9.42)–(9.43)): the
    sensitivity ``ψ = ∂ŷ/∂θ`` is filtered by the noise model's anti-causal transpose, ``JᵀHHᵀJ = (HᵀJ)ᵀ(HᵀJ)``
    (``lfilter`` on the time-reversed columns). Returns the covariance and the AR order of each log.
    """
    from scipy.signal import lfilter

    p = jac.shape[1]
    M = np.zeros((p, p))
    orders = []
    for J, r in _per_log(jac, resid_weighted, segments):
        if r.size == 0:
            orders.append(0)
            continue
        A, var = ar_model(r)
        orders.append(int(A.size - 1))
        HtJ = lfilter([1.0], A, J[::-1], axis=0)[::-1]
        M += var * (HtJ.T @ HtJ)
    P = np.linalg.pinv(jac.T @ jac)
    cov = P @ M @ P
    return 0.5 * (cov + cov.T), orders
