"""The design review: the checks a control engineer does before flashing a design (the margins and the grid
are computed in :mod:`cwstab.design.margins`, the text written in :mod:`cwstab.design.review_text`).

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
from cwstab.design.defaults import GridSpec
from cwstab.design.loop import loop_matrices, mpc_realisation, plant_from_discrete
from cwstab.design.margins import (
    DELAY_SCAN_MAX_SAMPLES,
    GAIN_SCAN_MAX,
    GRID_FACTORS,
    GRID_TD_OFFSETS,
    RobustnessGrid,
    delay_margin,
    gain_margins,
    robustness_grid,
    zero_eigenvalue_count,
)
from cwstab.errors import DesignError
from cwstab.estimators.registry import STRUCTURE_NAMES, structure_of

__all__ = [
    "DELAY_MARGIN_MIN_SAMPLES",
    "DELAY_SCAN_MAX_SAMPLES",
    "GAIN_MARGIN_DOWN_MAX",
    "GAIN_MARGIN_MIN",
    "GAIN_SCAN_MAX",
    "GRID_FACTORS",
    "GRID_TD_OFFSETS",
    "DesignReview",
    "RobustnessGrid",
    "delay_margin",
    "gain_margins",
    "review_design",
    "robustness_grid",
    "zero_eigenvalue_count",
]
GAIN_MARGIN_MIN = 2.0
"""Fragility threshold: the upper gain margin must be at least this factor (6 dB)."""
GAIN_MARGIN_DOWN_MAX = 0.5
"""Fragility threshold: the loop must stay stable down to this gain factor (−6 dB)."""
DELAY_MARGIN_MIN_SAMPLES = 1.0
"""Fragility threshold: the loop must tolerate at least this much extra plant delay, samples."""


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
        Eigenvalues of ``A_a − L C_a`` (na = the structure's observer states: 3, or 4 with the ramp or gust model).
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
        The wind-torque model of the observer and the prediction (a name of :data:`cwstab.registry.DISTURBANCE_MODELS`).
    structure_values : tuple of (str, float)
        Its own settings (``[observer] rate_tau_s`` of the ramp …) and their values; design.json's
        ``review.observer_<name>``.
    sensing : str
        The IMU estimator's channels and rate (``[observer] sensors = "all"``; its eigenvalues are then per IMU
        sample, bias states included); "" for the angle observer.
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
    disturbance: str = STRUCTURE_NAMES[0]
    structure_values: tuple[tuple[str, float], ...] = ()
    loop_zero_eigenvalues: int = 0
    sensing: str = ""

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
            **{f"observer_{k}": v for k, v in self.structure_values},
            "observer_poles": None if self.observer_poles is None else _cplx(np.array(self.observer_poles)),
            "observer_eigenvalues": _cplx(self.observer_eigenvalues),
            **({"observer_sensing": self.sensing} if self.sensing else {}),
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


def review_design(design: EstimationMPCDesign, settings: Settings, grid: GridSpec | None = None) -> DesignReview:
    """Review ``design``: observer, nominal loop, margins, conditioning and robustness grid.

    ``grid`` gives the robustness grid's factors and delay offsets (:func:`cwstab.design.defaults.review_grid`,
    from the model's identified intervals); default the paper-era ±30 % × Td ±2 samples.

    Raises
    ------
    DesignError
        The nominal closed loop is not asymptotically stable (the message gives the spectral radius).
    """
    ctrl = mpc_realisation(design)
    M = loop_matrices(ctrl, plant_from_discrete(design.dm))[0]
    eig = np.linalg.eigvals(M)
    eig = eig[np.lexsort((eig.imag, eig.real, -np.abs(eig)))]
    rho = float(np.abs(eig).max())
    if rho >= 1.0:
        raise DesignError(
            f"design: the nominal closed loop (plant + delay + observer + unconstrained MPC) is unstable: "
            f"spectral radius {rho:.6g} >= 1 (eigenvalue {complex(eig[0]):.4g}); "
            "change mpc.Np, mpc.q_theta, mpc.r_torque or mpc.terminal_weight"
        )
    g_up, g_dn = gain_margins(design, ctrl)
    dm_s, dm_samples = delay_margin(design, ctrl)
    grid_ = (
        robustness_grid(design, controller=ctrl)
        if grid is None
        else robustness_grid(design, grid.factors, grid.td_offsets, controller=ctrl)
    )
    warnings = _fragility(g_up, g_dn, dm_s, design.Ts, grid_)
    poles = tuple(settings.observer.poles) if design.observer.method == "place" else None
    sens = design.sensing
    sensing = ""
    if sens is not None:
        gyros = sens.aug.n - sens.n_wind
        sensing = f"{', '.join(sens.channel_names)} at {1.0 / sens.Ts_fast:g} Hz" + (
            f", {gyros} gyro-bias state{'s' if gyros > 1 else ''}" if gyros else ""
        )
    return DesignReview(
        observer_method=design.observer.method,
        observer_poles=poles,
        observer_eigenvalues=design.observer.error_eigenvalues if sens is None else sens.observer.error_eigenvalues,
        sensing=sensing,
        loop_eigenvalues=eig,
        loop_zero_eigenvalues=zero_eigenvalue_count(M, eig),
        spectral_radius=rho,
        gain_margin_up=g_up,
        gain_margin_down=g_dn,
        delay_margin_s=dm_s,
        delay_margin_samples=dm_samples,
        cond_H=float(np.linalg.cond(design.mpc.H)),
        grid=grid_,
        Ts=design.Ts,
        warnings=warnings,
        disturbance=structure_of(design.aug).name,
        structure_values=structure_of(design.aug).values(settings.observer),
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
