"""Inverse-dynamics (equation-error) identification, for integrating axes logged in closed loop.

An output-error simulation of an integrating plant (K = 0) driven open-loop by the logged torque
drifts without bound: any torque error — Coulomb friction, an offset — integrates twice. When the
log was taken in closed loop the measured trajectory stays bounded only because the controller
corrected that drift, so the simulation and the log part ways. The standard remedy (the EMPS
benchmark's own method, IDIM-LS) is to fit the equation of motion itself:

``τm(t − Td) + τd(t) = J θ'' + B θ' + K θ + Fc sign(θ') + c``

with θ' and θ'' from a zero-phase Butterworth low-pass (``filtfilt``) and central differences, the
torque filtered by the same filter (parallel filtering keeps the two sides consistent), and the
regression run on samples decimated to about four per filter cut-off period so that the filtered
residuals are close to uncorrelated (the standard errors assume so). The result is linear least
squares: fast and without local minima; Coulomb friction ``Fc`` and the offset ``c`` are optional.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt

from cwstab.errors import IdentificationError
from cwstab.identify.uncertainty import ar_covariance, corr_test
from cwstab.logs import RollLog
from cwstab.validate import FloatArray


@dataclass(frozen=True, eq=False)
class IDFit:
    """Inverse-dynamics estimate: coefficient names, values, covariance and per-log torque traces."""

    names: tuple[str, ...]
    coef: FloatArray
    cov: FloatArray
    t: tuple[FloatArray, ...]
    tau: tuple[FloatArray, ...]
    tau_hat: tuple[FloatArray, ...]
    cutoff_hz: float

    def value(self, name: str) -> float:
        """Coefficient ``name`` (0 when it was not estimated)."""
        return float(self.coef[self.names.index(name)]) if name in self.names else 0.0

    def stderr(self, name: str) -> float:
        """Standard error of ``name`` (0 when it was not estimated)."""
        if name not in self.names:
            return 0.0
        i = self.names.index(name)
        return float(np.sqrt(max(self.cov[i, i], 0.0)))


def _regressors(
    log: RollLog, names: Sequence[str], cutoff: float, Td: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    fs = 1.0 / log.Ts
    if cutoff >= 0.45 * fs:
        raise IdentificationError(
            f"{log.path}: inverse-dynamics cut-off {cutoff:g} Hz must be below 0.45 × the {fs:g} Hz sample rate"
        )
    bf, af = butter(4, cutoff / (fs / 2))
    if log.n < 30 * max(1, round(fs / cutoff)):
        raise IdentificationError(f"{log.path}: log too short for the inverse-dynamics filter ({log.n} samples)")
    th = filtfilt(bf, af, log.theta)
    dth = np.gradient(th, log.Ts)
    ddth = np.gradient(dth, log.Ts)
    um = np.interp(log.t - Td, log.t, log.tau_m) if Td > 0 else log.tau_m
    tau = filtfilt(bf, af, um + log.tau_d)
    cols = {"J": ddth, "B": dth, "K": th, "Fc": np.sign(dth), "offset": np.ones_like(th)}
    X = np.column_stack([cols[n] for n in names])
    q = max(1, int(fs / (4 * cutoff)))
    edge = max(int(0.02 * log.n), 4 * round(fs / cutoff))
    sl = slice(edge, log.n - edge, q)
    return X[sl], tau[sl], log.t[sl]


def fit_inverse_dynamics(
    logs: Sequence[RollLog],
    *,
    coulomb: bool,
    stiffness: bool,
    cutoff_hz: float | None,
    Td: float,
) -> IDFit:
    """Joint linear least squares over the logs (one offset for all; Fc only with ``coulomb``).

    Parameters
    ----------
    logs : sequence of RollLog
    coulomb : bool
        Estimate Coulomb friction ``Fc`` (N·m, or N for a prismatic axis) and a constant offset.
    stiffness : bool
        Estimate K; otherwise K = 0 (an integrating axis).
    cutoff_hz : float or None
        Low-pass cut-off, Hz; default a fifth of the slowest log's Nyquist frequency, at most 20 Hz.
    Td : float
        Known input delay, s, applied to the motor command (0 = none).
    """
    fs_min = min(1.0 / lg.Ts for lg in logs)
    cutoff = cutoff_hz if cutoff_hz is not None else min(0.1 * fs_min, 20.0)
    names = ["J", "B", *(["K"] if stiffness else []), *(["Fc", "offset"] if coulomb else [])]
    parts = [_regressors(lg, names, cutoff, Td) for lg in logs]
    X = np.vstack([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    scale = np.maximum(np.linalg.norm(X, axis=0), 1e-300)
    coef, *_ = np.linalg.lstsq(X / scale, y, rcond=None)
    coef = coef / scale
    r = y - X @ coef
    s2 = float(r @ r) / max(y.size - len(names), 1)
    cov = np.asarray(s2 * np.linalg.pinv(X.T @ X), dtype=float)
    segs = [p[1].size for p in parts]
    if any(not corr_test(r[a : a + n]).passed for a, n in zip(np.cumsum([0, *segs[:-1]]), segs, strict=True)):
        # coloured equation errors: the AR-noise sandwich, each variance at least the i.i.d. one (docs/identify.md)
        cov_ar, _ = ar_covariance(X, r, segs)
        d = np.sqrt(np.maximum(np.diag(cov_ar), np.diag(cov)) / np.maximum(np.diag(cov_ar), 1e-300))
        cov = np.asarray(cov_ar * np.outer(d, d), dtype=float)
    if coef[0] <= 0:
        raise IdentificationError(
            f"{logs[0].path}: inverse dynamics gives a non-positive inertia {coef[0]:.3g}: too little acceleration "
            "in the logs, or a wrong cut-off (--id-cutoff)"
        )
    return IDFit(
        names=tuple(names),
        coef=coef,
        cov=cov,
        t=tuple(p[2] for p in parts),
        tau=tuple(p[1] for p in parts),
        tau_hat=tuple(p[0] @ coef for p in parts),
        cutoff_hz=float(cutoff),
    )


def predict_torque(fit: IDFit, log: RollLog, Td: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Measured (filtered) and predicted torque of a validation log with a fitted model: (t, τ, τ̂)."""
    X, tau, t = _regressors(log, fit.names, fit.cutoff_hz, Td)
    return t, tau, X @ fit.coef
