"""Output-error fit of (J, K, B, Td) over one or more logs, with a robust start.

Stages (see ``docs/identify.md`` for the reasoning):

1.–2. **The start** is in :mod:`cwstab.identify.start` (scale-free: ARX with the delay scanned, ranked by
   variable projection, :func:`_project` here).
3. **Joint refinement** at the full sample rate with :func:`scipy.optimize.least_squares`
   over ``log J``, ``K`` (scaled, bounded below by 0 so that K = 0 — a free, integrating
   axis — is reachable; a log would not allow it), ``log B``, ``Td`` (continuous) and per log
   ``θ0, θ'0, offset``. Per-log weights 1/σ from a first pass make logs of different noise
   comparable.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from cwstab.identify.sim import unit_responses
from cwstab.validate import FloatArray

BoolArray = NDArray[np.bool_]


def block_mean(v: FloatArray, q: int) -> FloatArray:
    """Means of consecutive blocks of ``q`` samples (a trailing partial block is dropped)."""
    if q <= 1:
        return v
    n = (v.size // q) * q
    return np.asarray(v[:n].reshape(-1, q).mean(axis=1), dtype=float)


@dataclass(frozen=True, eq=False)
class FitData:
    """One log prepared for the fit.

    The model is simulated at the log's own rate from the inputs ``u``, ``d`` (``Ts``); the residual is
    taken on means of blocks of ``q`` samples (``y`` and ``mask`` are block-level). Block means of
    white noise are white, and the same linear operation is applied to the measurement and to the
    simulation, so this anti-alias decimation is exact for the model: it only makes high-rate logs cheap.
    """

    name: str
    Ts: float
    y: FloatArray
    u: FloatArray
    d: FloatArray
    mask: BoolArray
    """Samples (blocks) used in the residual."""
    q: int = 1
    """Block length, samples of ``Ts``."""
    rest: bool = False
    """The log starts at rest with no torque before it (no free initial state; see ``--initial``)."""
    offset: bool = True
    """Fit a constant sensor offset (``--offset free``); ``False``: the sensor reads 0 at rest (``zero``)."""

    @property
    def n_lin(self) -> int:
        """Linear nuisance parameters of the log: the offset (unless zero), and (θ0, θ'0) unless at rest."""
        return (0 if self.rest else 2) + int(self.offset)

    def lin_names(self) -> list[str]:
        """Names of the linear nuisance parameters, in column order."""
        return [*([] if self.rest else ["theta0", "omega0"]), *(["offset"] if self.offset else [])]

    def state(self, lin: FloatArray) -> tuple[float, float, float]:
        """``(θ0, θ'0, offset)`` from the log's linear parameters (zeros for those not fitted)."""
        v = dict(zip(self.lin_names(), (float(x) for x in lin), strict=True))
        return v.get("theta0", 0.0), v.get("omega0", 0.0), v.get("offset", 0.0)

    def decimated(self, target_Ts: float) -> FitData:
        """Block averages of measurement *and* inputs at about ``target_Ts`` (a start-stage approximation)."""
        q2 = max(1, round(target_Ts / (self.Ts * self.q)))
        q2 = min(q2, max(1, self.y.size // 10))
        if q2 == 1 and self.q == 1:
            return self
        qq = self.q * q2
        nb = self.y.size // q2
        y = block_mean(self.y, q2)[:nb]
        m = np.asarray(self.mask[: nb * q2].reshape(-1, q2).all(axis=1), dtype=bool) if q2 > 1 else self.mask[:nb]
        u, d = block_mean(self.u, qq)[:nb], block_mean(self.d, qq)[:nb]
        return FitData(self.name, self.Ts * qq, y, u, d, m, 1, self.rest, self.offset)

    def responses(self, a: float, b: float, Td: float, Tm: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Block means of :func:`unit_responses` (forced, free0, free1) for this log."""
        forced, f0, f1 = unit_responses(a, b, Td, self.Ts, self.u, self.d, Tm=Tm, rest=self.rest, free=not self.rest)
        nb = self.y.size
        return block_mean(forced, self.q)[:nb], block_mean(f0, self.q)[:nb], block_mean(f1, self.q)[:nb]

    def free_columns(self, f0: FloatArray, f1: FloatArray) -> FloatArray:
        """Columns of the linear nuisance parameters: (θ0, θ'0, offset) without those not fitted."""
        cols = [*([] if self.rest else [f0, f1]), *([np.ones_like(f0)] if self.offset else [])]
        return np.column_stack(cols) if cols else np.zeros((f0.size, 0))


@dataclass(frozen=True, eq=False)
class OEFit:
    """Result of the joint refinement.

    ``x`` is the optimiser's vector, ``names`` its entries; ``jac`` the weighted Jacobian at the
    optimum; ``resid`` per log (unweighted, block level, masked blocks zero), ``yhat`` per log.
    ``states`` per log (θ0, θ'0, offset), zeros for the state of a log that starts at rest.
    """

    J: float
    K: float
    B: float
    Td: float
    td_free: bool
    x: FloatArray
    names: tuple[str, ...]
    jac: FloatArray
    weights: FloatArray
    resid: tuple[FloatArray, ...]
    yhat: tuple[FloatArray, ...]
    forced: tuple[FloatArray, ...]
    states: tuple[tuple[float, float, float], ...]
    k_scale: float
    nfev: int
    Tm: float = 0.0
    tm_free: bool = False
    at_bound: tuple[str, ...] = ()
    """Physical parameters that ended on a search bound (``"Td"`` at ``max_delay``, ``"Tm"`` at ``max_lag``,
    ``"J"`` or ``"B"`` at e^±25 times their start: the fit ran away from the data's own scale)."""
    lag_free: tuple[float, float, float, float] | None = None
    """``(J, K, B, Td)`` of the converged lag-free fit that started the lag fit (the start of its refit)."""


def _project(
    data: Sequence[FitData], a: float, b: float, Td: float, Tm: float = 0.0
) -> tuple[float, float, FloatArray]:
    """VarPro: best ``1/J`` and per-log initial states/offsets for ``(a, b, Td, Tm)``; returns (rss, g, coefs)."""
    nlin = sum(dd.n_lin for dd in data)
    blocks_f, blocks_free = [], []
    ys = []
    col = 0
    for dd in data:
        forced, f0, f1 = dd.responses(a, b, Td, Tm)
        m = dd.mask
        cols = np.zeros((int(m.sum()), nlin))
        cols[:, col : col + dd.n_lin] = dd.free_columns(f0, f1)[m]
        col += dd.n_lin
        blocks_f.append(forced[m])
        blocks_free.append(cols)
        ys.append(dd.y[m])
    X = np.column_stack((np.concatenate(blocks_f), np.vstack(blocks_free)))
    y = np.concatenate(ys)
    scale = np.maximum(np.linalg.norm(X, axis=0), 1e-300)
    Xs = X / scale
    with np.errstate(all="ignore"):
        try:  # normal equations of the column-scaled problem: small, well conditioned, fast
            coef = np.linalg.solve(Xs.T @ Xs, Xs.T @ y) / scale
        except np.linalg.LinAlgError:
            coef = np.linalg.lstsq(Xs, y, rcond=None)[0] / scale
        r = y - X @ coef
    rss = float(r @ r)
    return (rss if math.isfinite(rss) else math.inf), float(coef[0]), coef[1:]


def lag_scale(J: float, K: float, B: float, Td: float) -> float:
    """Time scale of the lag search, s: ``max(Td, time_scale)`` (:func:`time_scale`).

    The wing (Td ≈ 1 s, ωn ≈ 2 rad/s) gets 1 s: the grid of the previous, absolute version."""
    return max(Td, time_scale(J, K, B))


def time_scale(J: float, K: float, B: float) -> float:
    """The plant's own time, s: the shorter of ``1/ωn = √(J/K)`` and ``J/B`` (``J/B`` without stiffness)."""
    vel = J / max(B, 1e-300)
    return min(math.sqrt(J / K), vel) if K > 0 else vel


def lag_start(
    data: Sequence[FitData], J: float, K: float, B: float, Td: float, *, td_free: bool = True
) -> tuple[float, float]:
    """Start of (Td, Tm) from a converged lag-free fit: its delay is about ``Td + Tm``, so the lag is
    searched on a grid with the sum kept (at block means of 1 % of :func:`lag_scale`)."""
    T = lag_scale(J, K, B, Td)
    fine = [dd.decimated(0.01 * T) for dd in data]
    best = (math.inf, Td, 0.02 * T)
    for f in (0.005, 0.01, 0.02, 0.035, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3):
        tm = f * T
        td = max(Td - tm, 0.0) if td_free else Td
        rss, g, _ = _project(fine, K / J, B / J, td, tm)
        if g > 0 and rss < best[0]:
            best = (rss, td, tm)
    return best[1], best[2]


def refine(
    data: Sequence[FitData],
    start: tuple[float, float, float, float],
    *,
    td_free: bool,
    max_delay: float,
    weights: FloatArray | None = None,
    x0: FloatArray | None = None,
    max_nfev: int | None = None,
    k_scale: float | None = None,
    Tm: float = 0.0,
    tm_free: bool = False,
    max_lag: float = 0.5,
) -> OEFit:
    """Stage 3: joint least-squares refinement at the full sample rate.

    ``x0`` (an earlier :attr:`OEFit.x`) warm-starts it; pass that fit's ``k_scale`` with it. With
    ``tm_free`` the motor lag is fitted in ``[0, max_lag]`` from ``Tm``; otherwise ``Tm`` is fixed.
    """
    J0, K0, B0, Td0 = start
    k_scale = k_scale if k_scale is not None else max(K0, 1e-3 * J0)
    w = np.ones(len(data)) if weights is None else weights
    names = ["logJ", "K/scale", "logB", *(["Td"] if td_free else []), *(["Tm"] if tm_free else [])]
    for dd in data:
        names += [f"{dd.name}:{n}" for n in dd.lin_names()]
    npar = 3 + int(td_free) + int(tm_free)
    i_td, i_tm = 3, 3 + int(td_free)
    offs = np.cumsum([npar, *(dd.n_lin for dd in data)])

    # with a fitted lag the optimiser sees S = Td + Tm (well determined) and Tm: far less correlated than (Td, Tm)
    sum_par = td_free and tm_free

    def unpack(x: FloatArray) -> tuple[float, float, float, float, float]:
        tm = float(x[i_tm]) if tm_free else Tm
        td = float(x[i_td]) if td_free else Td0
        if sum_par:
            td = max(td - tm, 0.0)
        return math.exp(x[0]), x[1] * k_scale, math.exp(x[2]), td, tm

    def simulate(x: FloatArray) -> tuple[list[FloatArray], list[FloatArray]]:
        J, K, B, Td, tm = unpack(x)
        outs, forced_all = [], []
        for i, dd in enumerate(data):
            forced, f0, f1 = dd.responses(K / J, B / J, Td, tm)
            lin = x[offs[i] : offs[i + 1]]
            outs.append(forced / J + dd.free_columns(f0, f1) @ lin)
            forced_all.append(forced / J)
        return outs, forced_all

    def fun(x: FloatArray) -> FloatArray:
        with np.errstate(all="ignore"):
            outs, _ = simulate(x)
            r = np.concatenate([w[i] * (dd.y - outs[i])[dd.mask] for i, dd in enumerate(data)])
        return np.where(np.isfinite(r), r, 1e150)

    if x0 is None:
        lin = _project(data, K0 / J0, B0 / J0, Td0, Tm)[2]
        x0 = np.array(
            [
                math.log(J0),
                K0 / k_scale,
                math.log(max(B0, 1e-9 * J0)),
                *([Td0 + Tm if sum_par else Td0] if td_free else []),
                *([Tm] if tm_free else []),
                *lin,
            ]
        )
    lo = np.full(x0.size, -np.inf)
    hi = np.full(x0.size, np.inf)
    lo[1] = 0.0
    lo[[0, 2]], hi[[0, 2]] = x0[[0, 2]] - 25.0, x0[[0, 2]] + 25.0  # e^±25: far beyond any plausible error
    if td_free:
        lo[i_td], hi[i_td] = 0.0, max_delay + (max_lag if sum_par else 0.0)
    if tm_free:
        lo[i_tm], hi[i_tm] = 0.0, max_lag
    x0 = np.clip(x0, lo + 1e-12 * np.isfinite(lo), hi - 1e-12 * np.isfinite(hi))
    res = least_squares(
        fun,
        x0,
        bounds=(lo, hi),
        x_scale="jac",
        method="trf",
        max_nfev=max_nfev or 100,
        xtol=1e-10,
        ftol=1e-10,
        gtol=1e-10,
    )
    J, K, B, Td, tm = unpack(res.x)
    outs, forced = simulate(res.x)
    resid = tuple(np.where(dd.mask, dd.y - outs[i], 0.0) for i, dd in enumerate(data))
    states = []
    for i, dd in enumerate(data):
        lin = res.x[offs[i] : offs[i + 1]]
        states.append(dd.state(lin))
    at_bound = []
    if (td_free and Td >= max_delay * (1 - 1e-6) - 1e-9) or (sum_par and res.x[i_td] >= hi[i_td] - 1e-9):
        at_bound.append("Td")
    if tm_free and tm >= max_lag * (1 - 1e-6) - 1e-9:
        at_bound.append("Tm")
    at_bound += log_bound_hits(res.x, lo, hi)
    return OEFit(
        J=J,
        K=K,
        B=B,
        Td=Td,
        td_free=td_free,
        x=res.x,
        names=tuple(names),
        jac=res.jac,
        weights=w,
        resid=resid,
        yhat=tuple(outs),
        forced=tuple(forced),
        states=tuple(states),
        k_scale=k_scale,
        nfev=int(res.nfev),
        Tm=tm,
        tm_free=tm_free,
        at_bound=tuple(at_bound),
    )


def log_bound_hits(x: FloatArray, lo: FloatArray, hi: FloatArray) -> list[str]:
    """``"J"`` and/or ``"B"`` when ``log J`` (``x[0]``) or ``log B`` (``x[2]``) ended within 1e-6 of its search
    bound (e^±25 around the start): a run-away fit, refused by the output-error verdicts."""
    return [name for i, name in ((0, "J"), (2, "B")) if min(x[i] - lo[i], hi[i] - x[i]) < 1e-6]


def fit_output_error(
    data: Sequence[FitData],
    *,
    td_free: bool,
    fixed_td: float,
    max_delay: float,
    tm_free: bool = False,
    max_lag: float = 0.5,
    start: tuple[float, float, float, float],
) -> OEFit:
    """Stage 3 from ``start`` ``(J, K, B, Td)`` (the scale-free start of :mod:`cwstab.identify.start`) with one
    reweighting pass (per-log σ); with ``tm_free`` the motor lag is fitted too."""
    if not td_free:
        start = (*start[:3], fixed_td)
    first = refine(data, start, td_free=td_free, max_delay=max_delay)
    lag_free = None
    if tm_free:  # from the converged lag-free fit, whose delay is about Td + Tm
        lag_free = (first.J, first.K, first.B, first.Td)
        td0, Tm = lag_start(data, first.J, first.K, first.B, first.Td, td_free=td_free)
        first = refine(
            data,
            (first.J, first.K, first.B, td0),
            td_free=td_free,
            max_delay=max_delay,
            Tm=Tm,
            tm_free=True,
            max_lag=max_lag,
        )
    if len(data) == 1:
        return dataclasses.replace(first, lag_free=lag_free)
    sig = np.array([max(float(np.std(r[dd.mask])), 1e-15) for r, dd in zip(first.resid, data, strict=True)])
    w = sig.min() / sig
    final = refine(
        data,
        (first.J, first.K, first.B, first.Td),
        td_free=td_free,
        max_delay=max_delay,
        weights=w,
        Tm=first.Tm,
        tm_free=tm_free,
        max_lag=max_lag,
    )
    return dataclasses.replace(final, lag_free=lag_free)
