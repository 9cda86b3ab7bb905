"""``cwstab_gains.h``: every constant the C controller needs, printed so that it round-trips exactly.

The header is a pure function of the design and the digest passed in (no timestamps, no paths), so
the same inputs give the same bytes. Floats are printed with ``%.9g`` after rounding to float32
(with an ``f`` suffix), doubles with ``%.17g``; both parse back to the identical binary value.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

import numpy as np

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import DesignError, ExportError
from cwstab.estimators.imu import c as imu_c
from cwstab.estimators.imu.c import EstimatorC
from cwstab.estimators.registry import structure_of

HEADER_NAME = "cwstab_gains.h"
"""File name of the generated header."""

ARRAY_DOC = """\
 * Names (stable; cwstab_controller.c relies on them). Arrays are row-major C arrays.
 *   CWSTAB_NP                 horizon Np, samples past the delay
 *   CWSTAB_NV                 free moves of the QP (move blocks; NP without blocking)
 *   CWSTAB_NC                 predicted outputs with the soft bound (constraint horizon; NP by default)
 *   CWSTAB_NB                 number of past commands buffered, tau_m(k-1) .. tau_m(k-NB)  (n_buffer)
 *   CWSTAB_NB_ALLOC           max(CWSTAB_NB, 1): array extent of the buffer (C has no empty arrays)
 *   CWSTAB_KD                 whole samples of input delay kd (Td = kd*Ts + frac)
 *   CWSTAB_HAS_B1             1 when the delay is fractional (the B1 tap on tau_m(k-kd-1) is used)
 *   CWSTAB_NX_AUG             observer states: 3 (theta rad, theta' rad/s, tau_w N*m), or 4 with the ramp
 *                             wind model (+ the torque rate r N*m/s: tau_w += Ts*r, r *= beta)
 *   CWSTAB_TS_S               sample time, s
 *   CWSTAB_DESIGN_HASH        string: content hash of the design.json these gains come from
 *   CWSTAB_DOUBLE             defined (1) only in a header generated with --double
 *   cwstab_real_t             float, or double with --double
 *   cwstab_A_a[NX][NX]        augmented state matrix A_a (observer model), NX = CWSTAB_NX_AUG
 *   cwstab_B0_a[NX]           augmented input tap on tau_m(k-kd), per N*m
 *   cwstab_B1_a[NX]           augmented input tap on tau_m(k-kd-1), per N*m (zero unless CWSTAB_HAS_B1)
 *   cwstab_L[NX]              observer gain on y - theta_hat; units (1, 1/s, N*m/rad[, N*m/(rad*s)])
 *   CWSTAB_NZ                 NB + NX: the prediction state z = (theta_hat, theta_hat', buf, tau_f[, r_hat]); the
 *                             free response past the delay is F = Phi_z z with Phi_z = [Phi_x | Phi_b | gamma
 *                             [| gamma_rate]] (design.json: mpc.Phi_x, mpc.Phi_b, mpc.gamma[, mpc.gamma_rate])
 *   cwstab_u_map[NZ]          explicit MPC law u(k) = k_first . F = u_map . z, N*m per z unit
 *   cwstab_fn_map[NV][NZ]     QP linear term fn = f_map . F = fn_map . z
 *   cwstab_Fc_map[NC][NZ]     free response of the NC constrained outputs, F[:NC] = Fc_map . z, rad
 *   cwstab_wind_alpha         wind-estimate low-pass: tau_f += alpha*(tau_w_hat - tau_f); 1 = no filter
 *   cwstab_tau_max            actuation limit, N*m (also the QP input scale)
 *   cwstab_Hn[NV][NV]         scaled QP Hessian in the free moves (v = w/tau_max, U = T w), dimensionless
 *   cwstab_Gn[NC][NV]         QP output rows: Y[:NC]/theta_max = Gn v + F[:NC]/theta_max
 *   cwstab_v_scale[NV]        per-move scaling: the QP variable is v/v_scale (bounds (1 +- tau_f/tau_max)/v_scale,
 *                             move u = tau_max v_scale x), dimensionless
 *   cwstab_theta_max          soft output bound, rad
 *   cwstab_rho                exact L1 penalty on the output slack (per unit of theta_max)
 *   CWSTAB_QP_ITER_CAP        DAQP iteration limit of one solve; a solve that reaches it is a counted fallback
 *   CWSTAB_GATE_REACQUIRE     rejections in a row after which the innovation gate opens (cwstab.safety)
 *   CWSTAB_GATE_STALE         bit-identical repeats that reject a reading; 0 = off
 *   CWSTAB_GATE_FAIL_SAMPLES  rejections in a row that declare a sensor failure
 *   CWSTAB_GATE_RUN_CAP       max of the two above: the run counter saturates there
 *   cwstab_gate_theta_bound   readings with |y| >= bound are rejected, rad
 *   cwstab_gate_innov         innovation gate, rad; 0 = none
 *   cwstab_gate_ramp_step     command change per sample towards zero in a sensor failure, N*m
 * Per step (as cwstab.controllers.mpc.EstimationMPC.step):
 *   accepted = gate(y, xh[0]);  tau_f += alpha*(xh[2] - tau_f);  z = (xh[0], xh[1], buf, tau_f[, xh[3]]);
 *   u = u_map . z  (or U[0] of the QP on fn = fn_map z, F[:NC] = Fc_map z);  tau = guard(u - tau_f);
 *   xh = A_a xh + B0_a tau(k-kd) + B1_a tau(k-kd-1) [+ L (y - xh[0]) if accepted];  push tau into buf."""


def format_real(value: float, *, double: bool) -> str:
    """One C floating literal that parses back to exactly ``value`` (float32-rounded unless ``double``)."""
    v = float(value)
    if not math.isfinite(v):
        raise ExportError(f"{HEADER_NAME}: cannot export a non-finite value ({v!r})")
    if double:
        text = f"{v:.17g}"
    else:
        with np.errstate(over="ignore"):
            v32 = float(np.float32(v))
        if not math.isfinite(v32):
            raise ExportError(f"{HEADER_NAME}: value {v!r} overflows float32; regenerate with --double")
        text = f"{v32:.9g}"
    if not any(c in text for c in ".e"):
        text += ".0"
    return text if double else text + "f"


def _array(name: str, values: np.ndarray, *, double: bool, unit: str, integer: str = "") -> str:
    a = np.asarray(values, dtype=float)
    dims = "".join(f"[{d}]" for d in a.shape)

    def fmt(v: float) -> str:
        return str(int(v)) if integer else format_real(v, double=double)

    if a.ndim == 1:
        body = "{" + ", ".join(fmt(v) for v in a) + "}"
    else:
        rows = ("    {" + ", ".join(fmt(v) for v in row) + "}" for row in a)
        body = "{\n" + ",\n".join(rows) + "\n}"
    ctype = integer or "cwstab_real_t"  # an integer type ("int", "signed char"), else the header's real
    return f"/* {unit} */\nstatic const {ctype} {name}{dims} = {body};\n"


def gate_bound_literal(bound: float, *, double: bool) -> float:
    """The reading bound as the C compares it: ``bound`` itself (double), else the smallest float32 >= it.

    The C gate rejects ``|y| >= bound`` on the reading in the precision it arrives in; Python rejects
    ``|y| >= bound`` in double. For every float32 reading y the two decisions are the same exactly
    when the float32 bound is ``bound`` rounded up: ``y < bound`` ⇔ ``y < ceil32(bound)``. Rounding to
    nearest (what :func:`format_real` does) gave ``float32(π/2) > π/2``, so the float C accepted the
    reading ``float32(π/2)`` that Python rejects (issue 19).
    """
    if double:
        return float(bound)
    b32 = np.float32(bound)
    if float(b32) < bound:
        b32 = np.nextafter(b32, np.float32(np.inf))
    return float(b32)


def low_part(values: np.ndarray) -> np.ndarray:
    """``values − float32(values)``, rounded to float32: with the float32 value, the gain to ≈ 2⁻⁴⁸ relative."""
    a = np.asarray(values, dtype=float)
    lo: np.ndarray = (a - a.astype(np.float32).astype(float)).astype(np.float32).astype(float)
    return lo


def observer_low_parts(design: EstimationMPCDesign) -> list[str]:
    """The float header's ``*_lo`` arrays: the observer gains' float32 rounding errors (issue 19).

    The float C sums the observer update in double-float (``cwstab_observer``): ``A_a = cwstab_A_a +
    cwstab_A_a_lo`` and so on. The float32 gains alone perturb the observer's dynamics by ≈ 6e-8
    relative, which moved the constrained command by up to 4.4e-4 τmax from Python's on the fuzz
    profile (docs/export.md "The observer in float").
    """
    aug = design.aug
    return [
        _array("cwstab_A_a_lo", low_part(aug.A), double=False, unit="A_a - (float)A_a"),
        _array("cwstab_B0_a_lo", low_part(aug.B0), double=False, unit="B0_a - (float)B0_a"),
        _array("cwstab_B1_a_lo", low_part(aug.B1), double=False, unit="B1_a - (float)B1_a"),
        _array("cwstab_L_lo", low_part(design.observer.L), double=False, unit="L - (float)L"),
    ]


def _scalar(name: str, value: float, *, double: bool, unit: str) -> str:
    return f"/* {unit} */\nstatic const cwstab_real_t {name} = {format_real(value, double=double)};\n"


def _comment_lines(lines: Iterable[str]) -> str:
    return "".join(f" * {ln}\n" if ln else " *\n" for ln in lines)


def phi_z_matrix(design: EstimationMPCDesign) -> np.ndarray:
    """``Φz`` (Np × (n_buffer + na)): ``F = Φz z`` with ``z = (θ̂, θ̂', τm(k−1) … τm(k−n), τf[, ṙ̂])``.

    ``[Φ | γ]`` with the torque alone (na = 3); ``[Φ | γ | Γ_w]`` with more wind states (the ramp's rate), whose
    estimates x̂[3:] are the last elements of z.
    """
    cols = [design.mpc.Phi, design.mpc.gamma[:, None]]
    if design.mpc.gamma_wind is not None:
        cols.append(design.mpc.gamma_wind)
    return np.hstack(cols)


def estimator_c(design: EstimationMPCDesign) -> EstimatorC | None:
    """The C part of the design's estimator when its family brings its own (the IMU estimator, ``sensing``).

    None: the angle observer, whose C is ``cwstab_controller.c``'s own. An ExportError when the family cannot
    export this design (e.g. too many channels).
    """
    if design.sensing is None:
        return None
    try:
        return imu_c.c_part(design.sensing)
    except DesignError as exc:
        raise ExportError(f"{HEADER_NAME}: {exc}") from exc


def c_export_refusal(design: EstimationMPCDesign) -> str | None:
    """Why ``design`` has no C export (its estimator family cannot export it), or None when it has one."""
    try:
        estimator_c(design)
    except ExportError as exc:
        return str(exc)
    return None


def estimator_arrays(part: EstimatorC, *, double: bool) -> list[str]:
    """The family's constants and initializer tables in the header's precision (a gate bound rounded up in float)."""
    out = []
    for a in part.arrays:
        ctype = {"int": "int", "schar": "signed char"}.get(a.kind, "")
        out.append(_array(a.name, np.asarray(a.values, dtype=float), double=double, unit=a.unit, integer=ctype))

    def value(v: float, kind: str) -> str:
        if kind == "int":
            return str(int(v))
        return format_real(gate_bound_literal(v, double=double) if kind == "bound" else v, double=double)

    for init in part.inits:
        rows = ", ".join("{" + ", ".join(value(v, k) for v, k in row) + "}" for row in init.rows)
        out.append(f"/* {init.comment} */\n#define {init.name} {{{rows}}}\n")
    return out


def _check_arrays(part: EstimatorC) -> None:
    values = [np.asarray(a.values, dtype=float) for a in part.arrays]
    values += [np.array([v for row in init.rows for v, _ in row]) for init in part.inits]
    if not all(np.all(np.isfinite(v)) for v in values):
        raise ExportError(f"{HEADER_NAME}: the estimator's C part has a non-finite value")


def check_observer_dimensions(design: EstimationMPCDesign) -> int:
    """The number of observer states (3 or more); an ExportError when the arrays disagree with it."""
    na = design.aug.n
    nw = design.mpc.n_wind
    if na < 3 or nw != na - 3 or design.observer.L.shape != (na,):
        raise ExportError(
            f"{HEADER_NAME}: observer with {na} states, L of shape {design.observer.L.shape} and {nw} wind "
            f"columns: expected one prediction column per wind state after the torque ({na - 3})"
        )
    return na


def _wind_text(design: EstimationMPCDesign) -> str:
    """The wind model's words in the header (its name and parameters; nothing for the paper's constant one)."""
    kind = structure_of(design.aug)
    if not kind.states:
        return ""
    values = [(d, f"{float(design.aug.A[2 + d.row, 2 + d.col]):.17g}") for d in kind.derived]
    wind = ", ".join(d.words.format(v) if d.words else f"{d.key} = {v}" for d, v in values)
    return f", {kind.name} wind model" + (f" ({wind})" if wind else "")


def render_gains_header(design: EstimationMPCDesign, digest: str, *, double: bool = False) -> str:
    """The text of ``cwstab_gains.h`` for ``design``.

    Parameters
    ----------
    design : EstimationMPCDesign
        The design to export.
    digest : str
        Content hash of the design (design.json's ``content_hash``), written into the header.
    double : bool
        Print ``double`` arrays (``%.17g``) instead of ``float`` (``%.9g`` with ``f`` suffixes).
    """
    if not re.fullmatch(r"[0-9A-Za-z_.:-]*", digest):
        raise ExportError(f"{HEADER_NAME}: digest {digest!r}: expected letters, digits, '_', '-', '.', ':'")
    dm, mpc, qp, m, gate = design.dm, design.mpc, design.qp, design.model, design.gate
    Np, nb = mpc.Np, dm.n_buffer
    na = check_observer_dimensions(design)
    part = estimator_c(design)
    if part is not None:  # the family's guard and wind filter (the same rules at the control sample time)
        gate, wind_alpha = part.guard, part.wind_alpha
        _check_arrays(part)
    else:
        wind_alpha = design.wind_alpha
    phi_z = phi_z_matrix(design)
    u_map = mpc.k_first @ phi_z
    fn_map = qp.f_map @ phi_z
    fc_map = phi_z[: qp.n_c]
    real = "double" if double else "float"
    td = "none" if m.Td is None else f"{m.Td:.17g} s"
    head = (
        "/* cwstab_gains.h: gains of the estimation-based MPC, generated by `cwstab design`. Do not edit.\n"
        + _comment_lines(
            [
                f"design content hash (design.json): {digest}",
                f"settings digest: {design.settings_digest}",
                f"model: J = {m.J:.17g} kg*m^2, K = {m.K:.17g} N*m/rad, B = {m.B:.17g} N*m*s/rad, Td = {td}",
                f"observer: {design.observer.method}{_wind_text(design)}; precision: {real}",
                "",
            ]
        )
        + ARRAY_DOC
        + ("" if part is None else "\n" + _comment_lines(part.doc).rstrip("\n"))
        + "\n */\n"
    )
    guard = "CWSTAB_GAINS_H"
    out = [head, f"#ifndef {guard}\n#define {guard}\n\n"]
    if double:
        out.append("#ifndef CWSTAB_DOUBLE\n#define CWSTAB_DOUBLE 1\n#endif\ntypedef double cwstab_real_t;\n\n")
    else:
        out.append(
            '#ifdef CWSTAB_DOUBLE\n#error "cwstab_gains.h was generated for float; regenerate with --double"\n'
            "#endif\ntypedef float cwstab_real_t;\n\n"
        )
    defines = [
        ("CWSTAB_NP", str(Np), "horizon, samples"),
        ("CWSTAB_NV", str(qp.n_v), "free moves of the QP"),
        ("CWSTAB_NC", str(qp.n_c), "constrained predicted outputs"),
        ("CWSTAB_NB", str(nb), "buffered past commands"),
        ("CWSTAB_NB_ALLOC", str(max(nb, 1)), "array extent of the buffer"),
        ("CWSTAB_NZ", str(nb + na), f"prediction state z = (theta_hat, theta_hat', buf, tau_f{', r_hat' * (na > 3)})"),
        ("CWSTAB_KD", str(dm.kd), "whole samples of delay"),
        ("CWSTAB_HAS_B1", "1" if nb > dm.kd else "0", "fractional delay tap in use"),
        ("CWSTAB_NX_AUG", str(na), "observer states"),
        ("CWSTAB_TS_S", format_real(dm.Ts, double=double), "sample time, s"),
        ("CWSTAB_DESIGN_HASH", f'"{digest}"', "design.json content hash"),
        ("CWSTAB_GATE_REACQUIRE", str(gate.reacquire), "gate opens after this many rejections in a row"),
        ("CWSTAB_GATE_STALE", str(gate.stale), "bit-identical repeats that reject; 0 = off"),
        ("CWSTAB_GATE_FAIL_SAMPLES", str(gate.fail_samples), "rejections in a row = sensor failure"),
        ("CWSTAB_QP_ITER_CAP", str(qp.iter_cap), "DAQP iteration cap; reaching it = fallback"),
        ("CWSTAB_GATE_RUN_CAP", str(max(gate.reacquire, gate.fail_samples)), "run counter saturation"),
    ]
    if part is not None:
        defines += list(part.defines)
    out.extend(f"#define {n} {v} /* {c} */\n" for n, v, c in defines)
    out.append("\n")
    aug = design.aug
    r_x, r_u, r_l = (", r N*m/s", ", -", ", N*m/(rad*s)") if na > 3 else ("", "", "")
    blocks = [
        _array("cwstab_A_a", aug.A, double=double, unit=f"A_a: rows/cols (theta rad, theta' rad/s, tau_w N*m{r_x})"),
        _array("cwstab_B0_a", aug.B0, double=double, unit=f"B0_a: (rad, rad/s, -{r_u}) per N*m on tau_m(k-kd)"),
        _array("cwstab_B1_a", aug.B1, double=double, unit=f"B1_a: (rad, rad/s, -{r_u}) per N*m on tau_m(k-kd-1)"),
        _array("cwstab_L", design.observer.L, double=double, unit=f"L: (1, 1/s, N*m/rad{r_l})"),
        _array("cwstab_u_map", u_map, double=double, unit="u_map = k_first Phi_z: N*m per z unit"),
        _array("cwstab_fn_map", fn_map, double=double, unit="fn_map = f_map Phi_z: QP linear term per z unit"),
        _array("cwstab_Fc_map", fc_map, double=double, unit="Fc_map = Phi_z[:NC]: rad per z unit"),
        _scalar("cwstab_wind_alpha", wind_alpha, double=double, unit="wind filter coefficient, -"),
        _scalar("cwstab_tau_max", design.tau_max, double=double, unit="actuation limit, N*m"),
        _array("cwstab_Hn", qp.Hn, double=double, unit="QP Hessian, dimensionless"),
        _array("cwstab_Gn", qp.Gn, double=double, unit="QP output rows, dimensionless"),
        _array("cwstab_v_scale", qp.scale, double=double, unit="move scaling: QP variable = v / v_scale, -"),
        _scalar("cwstab_theta_max", qp.theta_max, double=double, unit="soft output bound, rad"),
        _scalar("cwstab_rho", qp.rho, double=double, unit="slack penalty, -"),
        _scalar(
            "cwstab_gate_theta_bound",
            gate_bound_literal(gate.theta_bound, double=double),
            double=double,
            unit="sensor gate: |y| >= bound is rejected, rad (float: rounded up, gate_bound_literal)",
        ),
        _scalar("cwstab_gate_innov", gate.gate, double=double, unit="sensor gate: innovation gate (0 = none), rad"),
        _scalar("cwstab_gate_ramp_step", gate.ramp_step, double=double, unit="failure ramp per sample, N*m"),
    ]
    if not double:
        blocks += observer_low_parts(design)
    if part is not None:
        blocks += estimator_arrays(part, double=double)
    out.append("\n".join(blocks))
    out.append(f"\n#endif /* {guard} */\n")
    return "".join(out)
