"""The design review: the checks a control engineer does before flashing a design.

All checks run on the linear loop of :mod:`cwstab.design.loop` (plant + delay chain + observer +
wind filter + unconstrained MPC). Definitions (see docs/design.md): the loop is stable when its
spectral radius is below 1; the upper/lower gain margins are the factors ``g`` on the plant input
(``W → g W``) at which it first becomes unstable going up from 1 / down from 1; the delay margin is
the extra plant delay at which it first becomes unstable (whole samples and, through the exact
fractional model, seconds), the controller keeping its design delay; the robustness grid is the
spectral radius with the nominal controller on plants with J, K, B × 0.7 … 1.3 and Td ± 2 samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import (
    LoopStructure,
    PlantBatch,
    loop_matrices,
    loop_structure,
    model_batch,
    plant_from_discrete,
    spectral_radii,
)
from cwstab.errors import DesignError
from cwstab.validate import FloatArray

GAIN_MARGIN_MIN = 2.0
"""Fragility threshold: the upper gain margin must be at least this factor (6 dB)."""
GAIN_MARGIN_DOWN_MAX = 0.5
"""Fragility threshold: the loop must stay stable down to this gain factor (−6 dB)."""
DELAY_MARGIN_MIN_SAMPLES = 1.0
"""Fragility threshold: the loop must tolerate at least this much extra plant delay, samples."""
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


@dataclass(frozen=True, eq=False)
class DesignReview:
    """The checks of one design (see the module docstring and docs/design.md).

    Attributes
    ----------
    observer_method : str
        ``"place"`` or ``"kalman"``.
    observer_poles : tuple of complex or None
        Requested observer poles (pole placement), else None.
    observer_eigenvalues : (na,) complex array
        Eigenvalues of ``A_a − L C_a`` (na = 3 observer states, 4 with the ramp wind model).
    loop_eigenvalues : (n_buffer + 3 + na,) complex array
        Eigenvalues of the nominal closed loop, by decreasing modulus, as computed.
    loop_zero_eigenvalues : int
        How many of them are exactly 0 (see :func:`zero_eigenvalue_count`): with the design model as the
        plant the predictor cancels the delay chain, whose ``n_buffer`` eigenvalues at 0 form a Jordan block
        that floating point returns as a ring of radius ≈ eps^(1/k); they are the last ones of the array.
    spectral_radius : float
        Largest modulus of ``loop_eigenvalues``.
    gain_margin_up : float
        Smallest factor > 1 on the plant input that destabilises the loop; ``inf`` if none up to
        :data:`GAIN_SCAN_MAX`.
    gain_margin_down : float
        Largest factor < 1 that destabilises it; ``0`` if none down to ``1 / GAIN_SCAN_MAX``.
    delay_margin_s : float
        Smallest extra plant delay that destabilises the loop, s; ``inf`` if none up to
        :data:`DELAY_SCAN_MAX_SAMPLES` samples.
    delay_margin_samples : int
        Largest whole number of extra samples of plant delay such that 1 … that many are all stable.
    cond_H : float
        2-norm condition number of the MPC Hessian ``H``.
    grid : RobustnessGrid
        Spectral radius over the J, K, B, Td grid.
    warnings : tuple of str
        Fragility warnings with the numbers (empty if none).
    Ts : float
        Sample time, s.
    disturbance : str
        The wind-torque model of the observer and the prediction (``"constant"`` or ``"ramp"``).
    rate_tau_s : float or None
        Persistence of the estimated torque rate (ramp model), s; None for the constant model.
    """

    observer_method: str
    observer_poles: tuple[complex, ...] | None
    observer_eigenvalues: np.ndarray
    loop_eigenvalues: np.ndarray
    spectral_radius: float
    gain_margin_up: float
    gain_margin_down: float
    delay_margin_s: float
    delay_margin_samples: int
    cond_H: float
    grid: RobustnessGrid
    Ts: float
    warnings: tuple[str, ...] = field(default=())
    disturbance: str = "constant"
    rate_tau_s: float | None = None
    loop_zero_eigenvalues: int = 0

    @property
    def stable(self) -> bool:
        """True when the nominal loop is asymptotically stable."""
        return self.spectral_radius < 1.0

    @property
    def fragile(self) -> bool:
        """True when any fragility warning was raised."""
        return bool(self.warnings)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for design.json (complex as [re, im]; inf as None)."""
        g = self.grid
        return {
            "observer_method": self.observer_method,
            "observer_disturbance": self.disturbance,
            "observer_rate_tau_s": self.rate_tau_s,
            "observer_poles": None if self.observer_poles is None else _cplx(np.array(self.observer_poles)),
            "observer_eigenvalues": _cplx(self.observer_eigenvalues),
            "loop_eigenvalues": _cplx(self.loop_eigenvalues),
            "loop_zero_eigenvalues": self.loop_zero_eigenvalues,
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "gain_margin_up": _fin(self.gain_margin_up),
            "gain_margin_down": self.gain_margin_down,
            "delay_margin_s": _fin(self.delay_margin_s),
            "delay_margin_samples": self.delay_margin_samples,
            "cond_H": self.cond_H,
            "grid": {
                "J_factors": list(g.J_factors),
                "K_factors": list(g.K_factors),
                "B_factors": list(g.B_factors),
                "Td_offsets_samples": list(g.Td_offsets),
                "spectral_radius": g.radius.tolist(),
                "worst_radius": g.worst_radius,
                "worst_point": g.worst_point,
                "n_unstable": g.n_unstable,
                "n_points": int(g.radius.size),
            },
            "thresholds": {
                "gain_margin_min": GAIN_MARGIN_MIN,
                "gain_margin_down_max": GAIN_MARGIN_DOWN_MAX,
                "delay_margin_min_samples": DELAY_MARGIN_MIN_SAMPLES,
            },
            "warnings": list(self.warnings),
        }


def _cplx(z: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(z, dtype=complex)]


def _fin(v: float) -> float | None:
    return None if math.isinf(v) else v


def _radius_gain(ls: LoopStructure, nominal: PlantBatch, gains: FloatArray) -> FloatArray:
    plants = PlantBatch(
        A=np.repeat(nominal.A, gains.size, axis=0),
        W=np.repeat(nominal.W, gains.size, axis=0),
        Bw=np.repeat(nominal.Bw, gains.size, axis=0),
    )
    return spectral_radii(loop_matrices(ls, plants, gains))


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


def gain_margins(design: EstimationMPCDesign) -> tuple[float, float]:
    """(upper, lower) gain margins of the nominal loop: factors on the plant input (see :class:`DesignReview`)."""
    ls = loop_structure(design)
    nominal = plant_from_discrete(design.dm)

    def radius(g: float) -> float:
        return float(_radius_gain(ls, nominal, np.array([g]))[0])

    up = np.geomspace(1.0, GAIN_SCAN_MAX, 241)[1:]
    i = _first_crossing(_radius_gain(ls, nominal, up))
    g_up = math.inf if i is None else _bisect(radius, float(up[i - 1]) if i else 1.0, float(up[i]), 1e-6 * up[i])
    down = np.geomspace(1.0, 1.0 / GAIN_SCAN_MAX, 241)[1:]
    j = _first_crossing(_radius_gain(ls, nominal, down))
    g_dn = 0.0 if j is None else _bisect(radius, float(down[j - 1]) if j else 1.0, float(down[j]), 1e-6 * down[j])
    return g_up, g_dn


def delay_margin(design: EstimationMPCDesign) -> tuple[float, int]:
    """(seconds, whole samples) of extra plant delay the nominal loop tolerates (see :class:`DesignReview`)."""
    Ts = design.Ts
    steps = 20
    extra = np.arange(1, int(DELAY_SCAN_MAX_SAMPLES * steps) + 1) * (Ts / steps)
    plants = model_batch(design.model, Ts, dTd=extra)
    ls = loop_structure(design, plants.n)
    radii = spectral_radii(loop_matrices(ls, plants))
    whole = radii[steps - 1 :: steps]
    bad_whole = np.flatnonzero(whole >= 1.0)
    samples = int(bad_whole[0]) if bad_whole.size else int(DELAY_SCAN_MAX_SAMPLES)
    i = _first_crossing(radii)
    if i is None:
        return math.inf, samples

    def radius(dt: float) -> float:
        p = model_batch(design.model, Ts, dTd=np.array([dt]))
        return float(spectral_radii(loop_matrices(ls, p))[0])

    return _bisect(radius, float(extra[i - 1]) if i else 0.0, float(extra[i]), 1e-5 * Ts), samples


def robustness_grid(
    design: EstimationMPCDesign,
    factors: tuple[float, ...] = GRID_FACTORS,
    td_offsets: tuple[float, ...] = GRID_TD_OFFSETS,
) -> RobustnessGrid:
    """Spectral radius of the loop with the nominal controller on every plant of the grid."""
    Ts = design.Ts
    offsets = tuple(o for o in td_offsets if design.model.delay + o * Ts >= -1e-12)
    f = np.asarray(factors, dtype=float)
    JJ, KK, BB, OO = np.meshgrid(f, f, f, np.asarray(offsets) * Ts, indexing="ij")
    plants = model_batch(design.model, Ts, J=JJ, K=KK, B=BB, dTd=OO)
    ls = loop_structure(design, max(plants.n, design.dm.n_buffer))
    radius = spectral_radii(loop_matrices(ls, plants)).reshape(JJ.shape)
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


def review_design(design: EstimationMPCDesign, settings: Settings) -> DesignReview:
    """Review ``design``: observer, nominal loop, margins, conditioning and robustness grid.

    Raises
    ------
    DesignError
        The nominal closed loop is not asymptotically stable (the message gives the spectral radius).
    """
    ls = loop_structure(design)
    M = loop_matrices(ls, plant_from_discrete(design.dm))[0]
    eig = np.linalg.eigvals(M)
    eig = eig[np.lexsort((eig.imag, eig.real, -np.abs(eig)))]
    rho = float(np.abs(eig).max())
    if rho >= 1.0:
        raise DesignError(
            f"design: the nominal closed loop (plant + delay + observer + unconstrained MPC) is unstable: "
            f"spectral radius {rho:.6g} >= 1 (eigenvalue {complex(eig[0]):.4g}); "
            "change mpc.Np, mpc.q_theta, mpc.r_torque or mpc.terminal_weight"
        )
    g_up, g_dn = gain_margins(design)
    dm_s, dm_samples = delay_margin(design)
    grid = robustness_grid(design)
    warnings = _fragility(g_up, g_dn, dm_s, design.Ts, grid)
    poles = tuple(settings.observer.poles) if design.observer.method == "place" else None
    return DesignReview(
        observer_method=design.observer.method,
        observer_poles=poles,
        observer_eigenvalues=design.observer.error_eigenvalues,
        loop_eigenvalues=eig,
        loop_zero_eigenvalues=zero_eigenvalue_count(M, eig),
        spectral_radius=rho,
        gain_margin_up=g_up,
        gain_margin_down=g_dn,
        delay_margin_s=dm_s,
        delay_margin_samples=dm_samples,
        cond_H=float(np.linalg.cond(design.mpc.H)),
        grid=grid,
        Ts=design.Ts,
        warnings=warnings,
        disturbance="constant" if design.aug.rate_beta is None else "ramp",
        rate_tau_s=None if design.aug.rate_beta is None else settings.observer.rate_tau_s,
    )


def _fragility(g_up: float, g_dn: float, dm_s: float, Ts: float, grid: RobustnessGrid) -> tuple[str, ...]:
    out = []
    if g_up < GAIN_MARGIN_MIN:
        out.append(
            f"upper gain margin {g_up:.3g} ({20 * math.log10(g_up):.1f} dB) is below {GAIN_MARGIN_MIN:g} "
            f"({20 * math.log10(GAIN_MARGIN_MIN):.1f} dB)"
        )
    if g_dn > GAIN_MARGIN_DOWN_MAX:
        out.append(
            f"lower gain margin {g_dn:.3g} ({20 * math.log10(g_dn):.1f} dB) is above {GAIN_MARGIN_DOWN_MAX:g} "
            f"({20 * math.log10(GAIN_MARGIN_DOWN_MAX):.1f} dB)"
        )
    if dm_s < DELAY_MARGIN_MIN_SAMPLES * Ts:
        out.append(
            f"delay margin {dm_s:.3g} s ({dm_s / Ts:.2f} samples) is below {DELAY_MARGIN_MIN_SAMPLES:g} sample(s)"
        )
    if grid.n_unstable:
        w = grid.worst_point
        out.append(
            f"unstable at {grid.n_unstable} of {grid.radius.size} robustness-grid points; worst spectral radius "
            f"{grid.worst_radius:.4f} at J×{w['J_factor']:g}, K×{w['K_factor']:g}, B×{w['B_factor']:g}, "
            f"Td{w['Td_offset_samples']:+g} samples"
        )
    return tuple(out)


def _db(g: float) -> str:
    if math.isinf(g):
        return f"none up to ×{GAIN_SCAN_MAX:g}"
    if g == 0.0:
        return f"none down to ×{1 / GAIN_SCAN_MAX:g}"
    return f"{g:.4g} ({20 * math.log10(g):+.1f} dB)"


def _z(z: complex) -> str:
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 else f"{z.real:.6g} {'+' if z.imag >= 0 else '−'} {abs(z.imag):.6g}j"


def _wind_model(r: DesignReview) -> str:
    if r.disturbance == "ramp":
        return f"ramp wind model, {len(r.observer_eigenvalues)} states, rate persistence {r.rate_tau_s:g} s"
    return f"{r.disturbance} wind model, {len(r.observer_eigenvalues)} states"


def summary_lines(review: DesignReview) -> list[str]:
    """The review in a few lines (printed by ``cwstab design``)."""
    r, g = review, review.grid
    verdict = "stable" if r.stable else "UNSTABLE"
    dm = (
        "none found"
        if math.isinf(r.delay_margin_s)
        else f"{r.delay_margin_s:.4g} s ({r.delay_margin_s / r.Ts:.2f} samples)"
    )
    w = g.worst_point
    obs = ", ".join(_z(complex(z)) for z in r.observer_eigenvalues)
    lines = [
        f"observer ({r.observer_method}, {_wind_model(r)}) error eigenvalues: {obs}",
        (
            f"closed loop: {len(r.loop_eigenvalues)} eigenvalues ({r.loop_zero_eigenvalues} of them at 0, the delay "
            f"chain), spectral radius {r.spectral_radius:.6g} ({verdict})"
        ),
        f"gain margin: up {_db(r.gain_margin_up)}, down {_db(r.gain_margin_down)}",
        f"delay margin: {dm}; whole samples tolerated: {r.delay_margin_samples}",
        f"cond(H): {r.cond_H:.4g}",
        (
            f"robustness grid: {g.radius.size} plants, {g.n_unstable} unstable, worst radius {g.worst_radius:.4f} at "
            f"J×{w['J_factor']:g} K×{w['K_factor']:g} B×{w['B_factor']:g} Td{w['Td_offset_samples']:+g} samples"
        ),
    ]
    lines.extend(f"warning: {msg}" for msg in r.warnings)
    return lines


def review_markdown(review: DesignReview, *, title: str = "Design review") -> str:
    """The review as Markdown (design.md): summary, eigenvalues, margins, grid slices, thresholds."""
    r, g = review, review.grid
    out = [f"# {title}", "", *(f"- {ln}" for ln in summary_lines(r)), ""]
    out += ["## Observer", "", f"Method: {r.observer_method}; {_wind_model(r)}."]
    if r.disturbance == "ramp":
        out.append(
            "State (θ, θ', τw, ṙ): τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ; the MPC prediction adds γ_r ṙ̂ (docs/control.md)."
        )
    if r.observer_poles is not None:
        out.append(f"Requested poles: {', '.join(_z(complex(p)) for p in r.observer_poles)}.")
    out += ["", "| eigenvalue of A_a − L C_a | modulus |", "|---|---|"]
    out += [f"| {_z(complex(z))} | {abs(z):.6g} |" for z in r.observer_eigenvalues]
    out += ["", "## Closed loop (plant + delay chain + observer + wind filter + unconstrained MPC)", ""]
    out += ["| # | eigenvalue | modulus |", "|---|---|---|"]
    nz, n = r.loop_zero_eigenvalues, len(r.loop_eigenvalues)
    out += [f"| {i + 1} | {_z(complex(z))} | {abs(z):.6g} |" for i, z in enumerate(r.loop_eigenvalues[: n - nz])]
    if nz:
        ring = float(np.max(np.abs(r.loop_eigenvalues[n - nz :])))
        out.append(
            f"| {n - nz + 1}–{n} | 0 (× {nz}) | 0: the delay chain, cancelled by the prediction (a Jordan block; "
            f"floating point returns it as a ring of radius {ring:.2g}) |"
        )
    out += [
        "",
        "## Margins",
        "",
        "| check | value | threshold |",
        "|---|---|---|",
        f"| upper gain margin (factor on the plant input) | {_db(r.gain_margin_up)} | >= {GAIN_MARGIN_MIN:g} |",
        f"| lower gain margin | {_db(r.gain_margin_down)} | <= {GAIN_MARGIN_DOWN_MAX:g} |",
        "| delay margin (extra plant delay) | "
        + (
            f"none up to {DELAY_SCAN_MAX_SAMPLES:g} samples"
            if math.isinf(r.delay_margin_s)
            else f"{r.delay_margin_s:.4g} s"
        )
        + f" | >= {DELAY_MARGIN_MIN_SAMPLES:g} sample(s) = {DELAY_MARGIN_MIN_SAMPLES * r.Ts:g} s |",
        f"| whole extra samples tolerated | {r.delay_margin_samples} | |",
        f"| cond(H) | {r.cond_H:.4g} | |",
        "",
        "## Robustness grid",
        "",
        (
            f"Controller fixed at nominal; plant J, K, B × {g.J_factors[0]:g} … {g.J_factors[-1]:g}, "
            f"Td {g.Td_offsets[0]:+g} … {g.Td_offsets[-1]:+g} samples: {g.radius.size} plants, "
            f"{g.n_unstable} unstable. Worst spectral radius over J, K, B for each delay offset:"
        ),
        "",
        "| Td offset, samples | worst radius | at J, K, B factors |",
        "|---|---|---|",
    ]
    for t, off in enumerate(g.Td_offsets):
        sl = g.radius[..., t]
        i, j, k = np.unravel_index(int(np.argmax(sl)), sl.shape)
        out.append(f"| {off:+g} | {sl.max():.4f} | {g.J_factors[i]:g}, {g.K_factors[j]:g}, {g.B_factors[k]:g} |")
    out += ["", "## Verdict", ""]
    if r.warnings:
        out += [f"FRAGILE: {msg}." for msg in r.warnings]
    else:
        out.append("Stable at nominal, margins above the thresholds, stable over the whole grid.")
    return "\n".join(out) + "\n"
