"""Scale-free start of the output-error fit: ARX least squares with the delay scanned, ranked by VarPro.

Nothing here is in absolute units: every length is in samples of the log (or in multiples of a time that
comes from the data), so a 71 Hz oscillator at 610 Hz, a 0.3 Hz rig at 1 kHz and the wing at 50 Hz take the
same path, and rescaling time and torque rescales the start exactly.

1. **ARX on block means.** For block lengths ``Q = 1, 2, 4, …`` samples (while a log keeps at least 60 blocks)
   the discretised second-order model ``y_k = −a1 y_{k−1} − a2 y_{k−2} + b1 u_{k−1−d} + b2 u_{k−2−d}
   (+ e1 w_{k−1} + e2 w_{k−2}) + c`` is fitted by linear least squares for every input delay ``d`` of up to a
   quarter of the blocks (at most 48, and at most ``--max-delay``); the best ``d`` of each level gives one
   candidate ``(a = K/J, b = B/J, Td)`` from the discrete poles (``s = ln z / (Q Ts)``). Fine levels resolve fast
   plants and short delays, coarse levels slow plants (where the poles of a fine level crowd 1 and the
   equation-error fit is biased by the noise) and long delays.
2. **Ranking by output error.** Each candidate, and its neighbours ``a × {½, 1, 2}``, ``b × {⅓, 1, 3}``, is scored
   by variable projection (:func:`cwstab.identify.fit._project`: best ``1/J`` and per-log initial states and offsets,
   at the log's own rate) — the measure the final fit minimises, so a biased ARX level cannot win.
3. **Local search**: the delay on a grid of a quarter block around the winner, then ``(a, b)`` on a local
   multiplicative grid (as before).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.errors import IdentificationError
from cwstab.identify.fit import FitData, _project, block_mean
from cwstab.identify.sim import shift
from cwstab.validate import FloatArray

MIN_BLOCKS = 60
"""Fewest blocks per log at an ARX level."""
MAX_DELAY_BLOCKS = 48
"""Most delays scanned per ARX level, blocks."""


@dataclass(frozen=True)
class Candidate:
    """A start point: ``a = K/J`` (1/s²), ``b = B/J`` (1/s), ``Td`` (s) and the ARX level it came from."""

    a: float
    b: float
    Td: float
    level_Ts: float


def _varies(v: FloatArray) -> bool:
    return bool(np.ptp(v) > 1e-9 * max(1e-300, float(np.max(np.abs(v)))))


def _arx_level(
    data: Sequence[FitData], Q: int, max_delay: float, fixed_td: float | None
) -> tuple[Candidate, float] | None:
    """Best ARX candidate of one block length ``Q`` (samples) and its equation-error RSS."""
    rows = []
    for dd in data:
        y = block_mean(dd.y, Q)
        nb = y.size
        if nb < MIN_BLOCKS:
            return None
        u = block_mean(dd.u, Q)[:nb]
        w = block_mean(dd.d, Q)[:nb]
        rows.append((y, u, w, dd.rest))
    Tb = data[0].Ts * Q
    use_u = any(_varies(r[1]) or (r[3] and bool(np.any(r[1] != 0))) for r in rows)
    use_w = any(_varies(r[2]) for r in rows)
    n_min = min(r[0].size for r in rows)
    if fixed_td is not None:
        delays = [max(0, round(fixed_td / Tb))]
    elif use_u:
        dmax = min(n_min // 4, MAX_DELAY_BLOCKS, int(max_delay / Tb + 1e-9))
        delays = list(range(max(dmax, 0) + 1))
    else:
        delays = [0]
    best: tuple[float, int, FloatArray] | None = None
    nlog = len(rows)
    for dk in delays:
        Xs, ys = [], []
        for i, (y, u, w, rest) in enumerate(rows):
            fill = 0.0 if rest else float(u[0])
            cols = [-y[1:-1], -y[:-2]]
            if use_u:
                us = shift(u, dk, fill)
                cols += [us[1:-1], us[:-2]]
            if use_w:
                cols += [w[1:-1], w[:-2]]
            off = np.zeros((y.size - 2, nlog))
            off[:, i] = 1.0
            Xs.append(np.column_stack((*cols, off)))
            ys.append(y[2:])
        X = np.vstack(Xs)
        yy = np.concatenate(ys)
        scale = np.maximum(np.linalg.norm(X, axis=0), 1e-300)
        coef, *_ = np.linalg.lstsq(X / scale, yy, rcond=None)
        coef = coef / scale
        r = yy - X @ coef
        rss = float(r @ r)
        if math.isfinite(rss) and (best is None or rss < best[0]):
            best = (rss, dk, coef)
    if best is None:
        return None
    rss, dk, coef = best
    a1, a2 = float(coef[0]), float(coef[1])
    ab = _continuous(a1, a2, Tb)
    if ab is None:
        return None
    td = fixed_td if fixed_td is not None else dk * Tb
    return Candidate(ab[0], ab[1], td, Tb), rss


def _continuous(a1: float, a2: float, Tb: float) -> tuple[float, float] | None:
    """``(a, b)`` of ``s² + b s + a`` from the discrete denominator ``z² + a1 z + a2`` at step ``Tb``."""
    z = np.roots([1.0, a1, a2])
    real = bool(np.all(np.abs(z.imag) < 1e-12))
    # a real pole just outside 1 is an integrating axis seen through the noise: taken as at 1 (K = 0)
    if np.any(np.abs(z) >= (1.05 if real else 1.0)) or np.any(np.abs(z) < 1e-6):
        return None
    if real:
        zr = z.real
        if np.any(zr <= 0.0):
            return None
        s = np.log(np.minimum(zr, 1.0 - 1e-12))
        a, b = float(s[0] * s[1]), float(-(s[0] + s[1]))
    else:
        s = np.log(z[0])
        a, b = float(abs(s) ** 2), float(-2.0 * s.real)
    a, b = a / Tb**2, b / Tb
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0.0:
        return None
    return max(a, 0.0), b


def _score(data: Sequence[FitData], c: Candidate) -> float:
    rss, g, _ = _project(data, c.a, c.b, c.Td)
    return rss if g > 0 else math.inf


def arx_candidates(data: Sequence[FitData], *, max_delay: float, fixed_td: float | None) -> list[Candidate]:
    """Stage 1: one ARX candidate per block length and per group of logs of one sample rate (see the module
    docstring); logs at different rates are pooled only by the ranking."""
    groups: dict[float, list[FitData]] = {}
    for dd in data:
        key = next((k for k in groups if abs(k - dd.Ts) <= 1e-6 * dd.Ts), dd.Ts)
        groups.setdefault(key, []).append(dd)
    out = []
    for group in groups.values():
        Q = 1
        while min(dd.y.size for dd in group) // Q >= MIN_BLOCKS:
            got = _arx_level(group, Q, max_delay, fixed_td)
            if got is not None:
                out.append(got[0])
            Q *= 2
    return out


def start_estimate(
    data: Sequence[FitData], *, max_delay: float, fixed_td: float | None
) -> tuple[tuple[float, float, float, float], Candidate]:
    """Stages 1–3; returns ``(J, K, B, Td)`` and the winning ARX candidate.

    Raises
    ------
    IdentificationError
        No ARX level gives a stable second-order model with a positive inertia.
    """
    cands = arx_candidates(data, max_delay=max_delay, fixed_td=fixed_td)
    scored: list[tuple[float, Candidate]] = []
    for c in cands:
        for fa in (0.0, 0.5, 1.0, 2.0):
            for fb in (1 / 3, 1.0, 3.0):
                cc = Candidate(c.a * fa, c.b * fb, c.Td, c.level_Ts)
                scored.append((_score(data, cc), cc))
    scored = [s for s in scored if math.isfinite(s[0])]
    if not scored:
        raise IdentificationError(
            f"{data[0].name}: the fit cannot start: no block length gives a stable second-order model with a "
            "positive inertia (the roll does not follow the torque like a second-order plant)"
        )
    best = min(scored, key=lambda s: s[0])[1]
    a, b, td = best.a, best.b, best.Td
    if fixed_td is None:
        step = best.level_Ts / 4.0
        grid = [td + k * step for k in range(-8, 9) if 0.0 <= td + k * step <= max_delay]
        rss_td = [(r, t) for r, g, t in ((*_project(data, a, b, t)[:2], t) for t in grid) if g > 0]
        td = min(rss_td)[1] if rss_td else td
    loc = [(math.inf, a, b)]
    for fa in (0.7, 0.85, 1.0, 1.18, 1.4):
        for fb in (0.6, 0.8, 1.0, 1.25, 1.6):
            rss, g, _ = _project(data, a * fa, b * fb, td)
            if g > 0:
                loc.append((rss, a * fa, b * fb))
    _, a, b = min(loc)
    g = _project(data, a, b, td)[1]
    if g <= 0:
        raise IdentificationError(
            f"{data[0].name}: the fit cannot start: the start estimate has a non-positive inertia"
        )
    J = 1.0 / g
    return (J, a * J, b * J, td), best


def start_ratio(data: Sequence[FitData], start: tuple[float, float, float, float]) -> float:
    """How far the torques move the roll at the start, relative to what the start leaves: the largest over the
    logs of ``std(forced response) / std(residual)`` of the least-squares start (a property of the data, not
    of the final fit)."""
    J, K, B, Td = start
    _, _, coefs = _project(data, K / J, B / J, Td)
    best, col = 0.0, 0
    for dd in data:
        forced, f0, f1 = dd.responses(K / J, B / J, Td, 0.0)
        lin = coefs[col : col + dd.n_lin]
        col += dd.n_lin
        free = dd.free_columns(f0, f1) @ lin if dd.n_lin else 0.0
        r = (dd.y - forced / J - free)[dd.mask]
        f = (forced / J)[dd.mask]
        best = max(best, float(np.std(f)) / max(float(np.std(r)), 1e-300))
    return best
