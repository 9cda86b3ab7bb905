"""The review grid of a design: the plant perturbations the stability review checks, from the identified intervals.

J, K and B are scaled by 7 factors and the delay shifted by 9 offsets (:func:`review_grid`); at least the
paper-era ±30 % and ±20 % of Td, wider where the identified 95 % intervals are (docs/design.md). Re-exported by
:mod:`cwstab.design.defaults`, where it was written first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cwstab.model import RollModel

GRID_MIN_HALF = 0.3
"""Smallest half-width of the review grid's J, K, B factors (the paper-era ±30 %, wider than the ±10 % asked)."""
GRID_TD_FRAC = 0.2
"""Smallest half-width of the review grid's delay, as a fraction of Td (the wing's ±2 samples = ±0.2 s)."""


@dataclass(frozen=True)
class GridSpec:
    """The review grid of a design (:func:`cwstab.design.margins.robustness_grid`).

    Attributes
    ----------
    factors : tuple of float
        Factors on J, K and B (7, symmetric about 1).
    td_offsets : tuple of float
        Offsets of the plant delay, samples (9, symmetric about 0; fractional ones use the exact model).
    rule : str
        Where the half-widths came from.
    """

    factors: tuple[float, ...]
    td_offsets: tuple[float, ...]
    rule: str


GRID_FACTORS_WING: tuple[float, ...] = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
"""The ±30 % factors (= :data:`cwstab.design.margins.GRID_FACTORS`; a test checks it)."""
GRID_STEPS = (-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0)
"""The delay offsets as fractions of the delay half-width."""


def review_grid(model: RollModel, Ts: float, stderr: dict[str, float] | None = None) -> GridSpec:
    """The review grid for ``model`` at sample time ``Ts`` (s), from its identified standard errors (SI).

    J, K, B: ±h with h = max(30 %, the largest 95 % half-width 1.96·σ/value of J, K, B), at most 90 %; the
    delay: ±h_Td seconds with h_Td = max(20 % of Td, 1.96·σ_Td, Ts/10), as 9 offsets in samples. The nominal
    wing gives the paper-era grid exactly (±30 %, ±2 samples at Ts = 0.1 s).
    """
    se = {k: v for k, v in (stderr or {}).items() if math.isfinite(v)}
    rel = [1.96 * se[k] / abs(v) for k, v in (("J", model.J), ("K", model.K), ("B", model.B)) if k in se and v > 0]
    h = min(max([GRID_MIN_HALF, *rel]), 0.9)
    if h == GRID_MIN_HALF:
        factors = GRID_FACTORS_WING
        why = "J, K, B ±30 % (the minimum; the 95 % intervals are narrower)"
    else:
        factors = tuple(round(1.0 + h * i / 3.0, 12) for i in range(-3, 4))
        why = f"J, K, B ±{100 * h:.3g} % (the widest identified 95 % interval)"
    td = model.Td or 0.0
    cands = [(GRID_TD_FRAC * td, "20 % of Td"), (0.1 * Ts, "Ts/10")]
    if "Td" in se:
        cands.append((1.96 * se["Td"], "the identified 95 % interval"))
    h_td, td_why = max(cands)
    width = h_td / Ts
    return GridSpec(factors, tuple(width * f for f in GRID_STEPS), f"{why}; Td ±{h_td:.4g} s ({td_why})")
