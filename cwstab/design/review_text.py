"""The design review as text: the summary lines ``cwstab design`` prints and design.md's review section."""

from __future__ import annotations

import math

import numpy as np

from cwstab.design.margins import DELAY_SCAN_MAX_SAMPLES, GAIN_SCAN_MAX
from cwstab.design.review import DELAY_MARGIN_MIN_SAMPLES, GAIN_MARGIN_DOWN_MAX, GAIN_MARGIN_MIN, DesignReview
from cwstab.estimators.registry import structure


def _db(g: float) -> str:
    if math.isinf(g):
        return f"none up to ×{GAIN_SCAN_MAX:g}"
    if g == 0.0:
        return f"none down to ×{1 / GAIN_SCAN_MAX:g}"
    return f"{g:.4g} ({20 * math.log10(g):+.1f} dB)"


def _z(z: complex) -> str:
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 else f"{z.real:.6g} {'+' if z.imag >= 0 else '−'} {abs(z.imag):.6g}j"


def _wind_model(r: DesignReview) -> str:
    n = structure(r.disturbance).n_states if r.sensing else len(r.observer_eigenvalues)
    text = structure(r.disturbance).describe(n, r.structure_values)
    return f"{text}; IMU estimator on {r.sensing}, eigenvalues per IMU sample" if r.sensing else text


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
    if state := structure(r.disturbance).state_text:
        out.append(state)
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
