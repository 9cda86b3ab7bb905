"""Stability margins of the linear loop: gain and delay margins, the robustness grid, the zero eigenvalues.

Definitions (docs/design.md): the upper/lower gain margins are the factors ``g`` on the plant input
(``W → g W``) at which the loop first becomes unstable going up from 1 / down from 1; the delay margin is
the extra plant delay at which it first becomes unstable (whole samples and, through the exact fractional
model, seconds), the controller keeping its design delay; the robustness grid is the spectral radius with
the nominal controller on plants with J, K, B × 0.7 … 1.3 and Td ± 2 samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import (
    PlantBatch,
    loop_matrices,
    model_batch,
    mpc_realisation,
    plant_from_discrete,
    spectral_radii,
)
from cwstab.realisation import Realisation
from cwstab.validate import FloatArray

GRID_FACTORS = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
"""Factors on J, K and B of the robustness grid."""
GRID_TD_OFFSETS = (-2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0)
"""Offsets of the plant delay in the robustness grid, samples (half samples use the exact fractional model)."""
GAIN_SCAN_MAX = 100.0
"""Largest gain factor scanned for the upper gain margin."""
DELAY_SCAN_MAX_SAMPLES = 20.0
"""Largest extra delay scanned for the delay margin, samples."""


@dataclass(frozen=True, eq=False)
class RobustnessGrid:
    """Spectral radius of the loop over a grid of plants, the controller fixed at nominal.

    Attributes
    ----------
    J_factors, K_factors, B_factors : tuple of float
        Factors on the design model's J, K, B.
    Td_offsets : tuple of float
        Offsets of the plant delay, samples (offsets giving a negative delay are left out).
    radius : (nJ, nK, nB, nTd) array
        Spectral radius of the loop at each point.
    """

    J_factors: tuple[float, ...]
    K_factors: tuple[float, ...]
    B_factors: tuple[float, ...]
    Td_offsets: tuple[float, ...]
    radius: FloatArray

    def span_text(self) -> str:
        """The grid's extent in words, e.g. ``"J, K, B ±30 %, Td −2 … +2 samples"`` (the report's wording)."""
        half = max(abs(f - 1.0) for f in (*self.J_factors, *self.K_factors, *self.B_factors))
        lo, hi = min(self.Td_offsets), max(self.Td_offsets)
        td = f"±{hi:.3g} samples" if math.isclose(-lo, hi) else f"{lo:+.3g} … {hi:+.3g} samples"
        return f"J, K, B ±{100 * half:.3g} %, Td {td}"

    @property
    def worst_radius(self) -> float:
        """Largest spectral radius over the grid."""
        return float(self.radius.max())

    @property
    def worst_point(self) -> dict[str, float]:
        """Factors and delay offset (samples) of the worst point."""
        i, j, k, t = np.unravel_index(int(np.argmax(self.radius)), self.radius.shape)
        return {
            "J_factor": self.J_factors[i],
            "K_factor": self.K_factors[j],
            "B_factor": self.B_factors[k],
            "Td_offset_samples": self.Td_offsets[t],
        }

    @property
    def n_unstable(self) -> int:
        """Grid points whose loop is not asymptotically stable (radius >= 1)."""
        return int(np.count_nonzero(self.radius >= 1.0))


def _radius_gain(ctrl: Realisation, nominal: PlantBatch, gains: FloatArray) -> FloatArray:
    plants = PlantBatch(
        A=np.repeat(nominal.A, gains.size, axis=0),
        W=np.repeat(nominal.W, gains.size, axis=0),
        Bw=np.repeat(nominal.Bw, gains.size, axis=0),
        Ts=nominal.Ts,
        params=None if nominal.params is None else np.repeat(nominal.params, gains.size, axis=0),
    )
    return spectral_radii(loop_matrices(ctrl, plants, gains))


def _first_crossing(radii: FloatArray) -> int | None:
    bad = np.flatnonzero(radii >= 1.0)
    return int(bad[0]) if bad.size else None


def _bisect(fn: Any, good: float, bad: float, tol: float) -> float:
    """Boundary between a stable ``good`` and an unstable ``bad`` argument of the radius ``fn``."""
    while abs(bad - good) > tol:
        mid = 0.5 * (good + bad)
        if fn(mid) >= 1.0:
            bad = mid
        else:
            good = mid
    return bad


def gain_margins(design: EstimationMPCDesign, controller: Realisation | None = None) -> tuple[float, float]:
    """(upper, lower) gain margins of the nominal loop: factors on the plant input (see :class:`DesignReview`).

    ``controller`` is the realisation reviewed (at the design's sample time); the design's MPC by default.
    """
    ctrl = mpc_realisation(design) if controller is None else controller
    nominal = plant_from_discrete(design.dm)

    def radius(g: float) -> float:
        return float(_radius_gain(ctrl, nominal, np.array([g]))[0])

    up = np.geomspace(1.0, GAIN_SCAN_MAX, 241)[1:]
    i = _first_crossing(_radius_gain(ctrl, nominal, up))
    g_up = math.inf if i is None else _bisect(radius, float(up[i - 1]) if i else 1.0, float(up[i]), 1e-6 * up[i])
    down = np.geomspace(1.0, 1.0 / GAIN_SCAN_MAX, 241)[1:]
    j = _first_crossing(_radius_gain(ctrl, nominal, down))
    g_dn = 0.0 if j is None else _bisect(radius, float(down[j - 1]) if j else 1.0, float(down[j]), 1e-6 * down[j])
    return g_up, g_dn


def delay_margin(design: EstimationMPCDesign, controller: Realisation | None = None) -> tuple[float, int]:
    """(seconds, whole samples) of extra plant delay the nominal loop tolerates (see :class:`DesignReview`).

    ``controller`` is the realisation reviewed; the design's MPC by default.
    """
    ctrl = mpc_realisation(design) if controller is None else controller
    Ts = ctrl.dt
    steps = 20
    extra = np.arange(1, int(DELAY_SCAN_MAX_SAMPLES * steps) + 1) * (Ts / steps)
    plants = model_batch(design.model, Ts, dTd=extra)
    radii = spectral_radii(loop_matrices(ctrl, plants))
    whole = radii[steps - 1 :: steps]
    bad_whole = np.flatnonzero(whole >= 1.0)
    samples = int(bad_whole[0]) if bad_whole.size else int(DELAY_SCAN_MAX_SAMPLES)
    i = _first_crossing(radii)
    if i is None:
        return math.inf, samples

    def radius(dt: float) -> float:
        p = model_batch(design.model, Ts, dTd=np.array([dt]))
        return float(spectral_radii(loop_matrices(ctrl, p))[0])

    return _bisect(radius, float(extra[i - 1]) if i else 0.0, float(extra[i]), 1e-5 * Ts), samples


def robustness_grid(
    design: EstimationMPCDesign,
    factors: tuple[float, ...] = GRID_FACTORS,
    td_offsets: tuple[float, ...] = GRID_TD_OFFSETS,
    controller: Realisation | None = None,
) -> RobustnessGrid:
    """Spectral radius of the loop with the nominal controller on every plant of the grid.

    ``controller`` is the realisation reviewed; the design's MPC by default.
    """
    ctrl = mpc_realisation(design) if controller is None else controller
    Ts = ctrl.dt
    offsets = tuple(o for o in td_offsets if design.model.delay + o * Ts >= -1e-12)
    f = np.asarray(factors, dtype=float)
    JJ, KK, BB, OO = np.meshgrid(f, f, f, np.asarray(offsets) * Ts, indexing="ij")
    plants = model_batch(design.model, Ts, J=JJ, K=KK, B=BB, dTd=OO)
    radius = spectral_radii(loop_matrices(ctrl, plants)).reshape(JJ.shape)
    return RobustnessGrid(tuple(factors), tuple(factors), tuple(factors), offsets, radius)


def zero_eigenvalue_count(M: np.ndarray, eig: np.ndarray, rtol: float = 1e-12) -> int:
    """Algebraic multiplicity of the eigenvalue 0 of ``M``: the nullity of ``M^m`` (m = its size).

    A k-fold defective zero eigenvalue comes back from ``eigvals`` as a ring of radius ≈ (eps‖M‖)^(1/k)
    (0.03 for k = 10), which reads like real dynamics; the null space of ``M^m`` has exactly its dimension.
    Counted singular values are at most ``rtol`` of the largest, and never more than the eigenvalues of
    modulus below 0.1 (``eig``), so a merely ill-conditioned matrix is not miscounted.
    """
    m = M.shape[0]
    if m == 0:
        return 0
    sv = np.linalg.svd(np.linalg.matrix_power(M, m), compute_uv=False)
    null = int(np.count_nonzero(sv <= rtol * max(float(sv[0]), 1e-300)))
    return min(null, int(np.count_nonzero(np.abs(eig) < 0.1)))
