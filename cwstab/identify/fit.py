"""Output-error fit of (J, K, B, Td) over one or more logs, with a robust start.

Stages (see ``docs/identify.md`` for the reasoning):

1. **Start by grid + variable projection** on block-averaged data at about 20 Hz: for
   ``a = K/J`` and ``b = B/J`` on a log grid (and a few delays), the simulated output is linear
   in ``1/J`` and in each log's initial state and offset, so one least-squares solve per grid
   point gives its best residual. No ARX bias from the IMU noise, no local minimum of the phase.
2. **Delay search**: with ``(a, b)`` from stage 1, a line search over Td on a grid of
   ``min(Ts, 50 ms)`` steps.
3. **Joint refinement** at the full sample rate with :func:`scipy.optimize.least_squares`
   over ``log J``, ``K`` (scaled, bounded below by 0 so that K = 0 — a free, integrating
   axis — is reachable; a log would not allow it), ``log B``, ``Td`` (continuous) and per log
   ``θ0, θ'0, offset``. Per-log weights 1/σ from a first pass make logs of different noise
   comparable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from cwstab.errors import IdentificationError
from cwstab.identify.sim import unit_responses
from cwstab.validate import FloatArray

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class FitData:
    """One log prepared for the fit: samples, inputs and the mask of usable samples."""

    name: str
    Ts: float
    y: FloatArray
    u: FloatArray
    d: FloatArray
    mask: BoolArray
    """Samples used in the residual."""

    def decimated(self, target_Ts: float) -> FitData:
        """Block averages over ``q = round(target_Ts / Ts)`` samples (a start-stage approximation)."""
        q = max(1, round(target_Ts / self.Ts))
        if q == 1:
            return self
        n = (self.y.size // q) * q

        def avg(v: FloatArray) -> FloatArray:
            return np.asarray(v[:n].reshape(-1, q).mean(axis=1), dtype=float)

        m = np.asarray(self.mask[:n].reshape(-1, q).all(axis=1), dtype=bool)
        return FitData(self.name, self.Ts * q, avg(self.y), avg(self.u), avg(self.d), m)


@dataclass(frozen=True, eq=False)
class OEFit:
    """Result of the joint refinement.

    ``x`` is the optimiser's vector, ``names`` its entries; ``jac`` the weighted Jacobian at the
    optimum; ``resid`` per log (unweighted, masked samples zero), ``yhat`` per log.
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


def _project(data: Sequence[FitData], a: float, b: float, Td: float) -> tuple[float, float, FloatArray]:
    """VarPro: best ``1/J`` and per-log initial states/offsets for ``(a, b, Td)``; returns (rss, g, coefs)."""
    L = len(data)
    blocks_f, blocks_free = [], []
    ys = []
    for i, dd in enumerate(data):
        forced, f0, f1 = unit_responses(a, b, Td, dd.Ts, dd.u, dd.d)
        m = dd.mask
        cols = np.zeros((int(m.sum()), 3 * L))
        cols[:, 3 * i] = f0[m]
        cols[:, 3 * i + 1] = f1[m]
        cols[:, 3 * i + 2] = 1.0
        blocks_f.append(forced[m])
        blocks_free.append(cols)
        ys.append(dd.y[m])
    X = np.column_stack((np.concatenate(blocks_f), np.vstack(blocks_free)))
    y = np.concatenate(ys)
    scale = np.maximum(np.linalg.norm(X, axis=0), 1e-300)
    Xs = X / scale
    try:  # normal equations of the column-scaled problem: small, well conditioned, fast
        coef = np.linalg.solve(Xs.T @ Xs, Xs.T @ y) / scale
    except np.linalg.LinAlgError:
        coef = np.linalg.lstsq(Xs, y, rcond=None)[0] / scale
    r = y - X @ coef
    return float(r @ r), float(coef[0]), coef[1:]


def start_estimate(
    data: Sequence[FitData], td_grid: Sequence[float], *, fixed_td: float | None
) -> tuple[float, float, float, float]:
    """Stages 1–2: grid over (K/J, B/J[, Td]) with variable projection; returns (J, K, B, Td)."""
    coarse = [dd.decimated(0.1) for dd in data]
    medium = [dd.decimated(0.05) for dd in data]
    a_grid = np.concatenate(([0.0], np.logspace(-2, 2.4, 18)))  # ωn from 0 to 16 rad/s
    b_grid = np.logspace(-2.5, 1.5, 13)
    if fixed_td is not None:
        td_coarse: list[float] = [fixed_td]
    else:
        td_coarse = sorted({min(td_grid, key=lambda v: abs(v - c)) for c in (0.0, 0.7, 1.5, 2.5)})
    best = (math.inf, 1.0, 1.0, 0.0)
    for a in a_grid:
        for b in b_grid:
            for td in td_coarse:
                rss, g, _ = _project(coarse, float(a), float(b), td)
                if g > 0 and rss < best[0]:
                    best = (rss, float(a), float(b), td)
    if not math.isfinite(best[0]):
        raise IdentificationError(
            f"{data[0].name}: no model with a positive inertia explains the logs (the roll does not follow the torque)"
        )
    _, a, b, td = best
    if fixed_td is None:
        rss_td = [(r, t) for r, g, t in ((*_project(medium, a, b, t)[:2], t) for t in td_grid) if g > 0]
        td = min(rss_td)[1] if rss_td else td
    # refine (a, b) once more at that delay on a local grid (positive inertia only)
    loc = [(math.inf, a, b)]
    for fa in (0.7, 0.85, 1.0, 1.18, 1.4):
        for fb in (0.6, 0.8, 1.0, 1.25, 1.6):
            rss, g, _ = _project(medium, a * fa, b * fb, td)
            if g > 0:
                loc.append((rss, a * fa, b * fb))
    _, a, b = min(loc)
    g = _project(data, a, b, td)[1]
    if g <= 0:
        g = _project(coarse, a, b, td)[1]
    if g <= 0:
        raise IdentificationError(
            f"{data[0].name}: the start estimate has a non-positive inertia (no usable excitation)"
        )
    J = 1.0 / g
    return J, a * J, b * J, td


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
) -> OEFit:
    """Stage 3: joint least-squares refinement at the full sample rate.

    ``x0`` (an earlier :attr:`OEFit.x`) warm-starts it; pass that fit's ``k_scale`` with it.
    """
    J0, K0, B0, Td0 = start
    L = len(data)
    k_scale = k_scale if k_scale is not None else max(K0, 1e-3 * J0)
    w = np.ones(L) if weights is None else weights
    names = ["logJ", "K/scale", "logB", *(["Td"] if td_free else [])]
    for dd in data:
        names += [f"{dd.name}:theta0", f"{dd.name}:omega0", f"{dd.name}:offset"]
    npar = 3 + int(td_free)

    def unpack(x: FloatArray) -> tuple[float, float, float, float]:
        return (math.exp(x[0]), x[1] * k_scale, math.exp(x[2]), float(x[3]) if td_free else Td0)

    def simulate(x: FloatArray) -> tuple[list[FloatArray], list[FloatArray]]:
        J, K, B, Td = unpack(x)
        outs, forced_all = [], []
        for i, dd in enumerate(data):
            forced, f0, f1 = unit_responses(K / J, B / J, Td, dd.Ts, dd.u, dd.d)
            th0, om0, c = x[npar + 3 * i : npar + 3 * i + 3]
            outs.append(forced / J + th0 * f0 + om0 * f1 + c)
            forced_all.append(forced / J)
        return outs, forced_all

    def fun(x: FloatArray) -> FloatArray:
        outs, _ = simulate(x)
        return np.concatenate([w[i] * (dd.y - outs[i])[dd.mask] for i, dd in enumerate(data)])

    if x0 is None:
        lin = _project(data, K0 / J0, B0 / J0, Td0)[2]
        x0 = np.array([math.log(J0), K0 / k_scale, math.log(max(B0, 1e-9 * J0)), *([Td0] if td_free else []), *lin])
    lo = np.full(x0.size, -np.inf)
    hi = np.full(x0.size, np.inf)
    lo[1] = 0.0
    lo[[0, 2]], hi[[0, 2]] = x0[[0, 2]] - 25.0, x0[[0, 2]] + 25.0  # e^±25: far beyond any plausible error
    if td_free:
        lo[3], hi[3] = 0.0, max_delay
    x0 = np.clip(x0, lo + 1e-12 * np.isfinite(lo), hi)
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
    J, K, B, Td = unpack(res.x)
    outs, forced = simulate(res.x)
    resid = tuple(np.where(dd.mask, dd.y - outs[i], 0.0) for i, dd in enumerate(data))
    states = tuple(
        (float(res.x[npar + 3 * i]), float(res.x[npar + 3 * i + 1]), float(res.x[npar + 3 * i + 2])) for i in range(L)
    )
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
        states=states,
        k_scale=k_scale,
        nfev=int(res.nfev),
    )


def fit_output_error(data: Sequence[FitData], *, td_free: bool, fixed_td: float, max_delay: float) -> OEFit:
    """Stages 1–3 with one reweighting pass (per-log σ)."""
    step = 0.02  # the grid only brackets Td; the refinement makes it continuous
    td_grid = list(np.arange(0.0, max_delay + 1e-9, step))
    start = start_estimate(data, td_grid, fixed_td=None if td_free else fixed_td)
    if not td_free:
        start = (*start[:3], fixed_td)
    first = refine(data, start, td_free=td_free, max_delay=max_delay)
    sig = np.array([max(float(np.std(r[dd.mask])), 1e-15) for r, dd in zip(first.resid, data, strict=True)])
    if len(data) == 1:
        return first
    w = sig.min() / sig
    return refine(data, (first.J, first.K, first.B, first.Td), td_free=td_free, max_delay=max_delay, weights=w)
