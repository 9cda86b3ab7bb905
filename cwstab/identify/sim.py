"""Vectorised exact simulation of the roll model for the fit (no Python loop per sample).

With ``a = K/J``, ``b = B/J`` the plant is ``θ'' = −a θ − b θ' + (τm(t − Td) + τd(t)) / J``.
Between samples the inputs are held (ZOH), so the sampled response is exact: the ZOH transfer
function ``(c1 z⁻¹ + c2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)`` of ``(e^{A Ts}, Γ)`` is run by
:func:`scipy.signal.lfilter`. The delay ``Td = kd·Ts + f`` shifts the motor command by ``kd``
samples and splits it over two taps (the part of the interval still driven by the older command),
exactly as :meth:`cwstab.model.RollModel.discretize` does. Before the log starts the commands are
taken as held at their first value; the initial state enters through the free response.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.signal import lfilter

from cwstab.validate import FloatArray


def zoh2(a: float, b: float, h: float) -> tuple[FloatArray, FloatArray]:
    """Closed-form ZOH of ``θ'' = −a θ − b θ' + u``: ``(e^{A h}, ∫_0^h e^{A s} ds [0, 1]ᵀ)``.

    Same result as :func:`cwstab.model.zoh` (to rounding) without a matrix exponential, which
    the start grid would call thousands of times. With ``s = −b/2`` and ``δ = b²/4 − a``,
    ``e^{At} = e^{st}(C(t) I + S(t)(A − sI))`` where ``C``/``S`` are cosh/sinh (δ > 0),
    cos/sin (δ < 0) or their series (δ ≈ 0). The step integral uses a Taylor series when
    ``a h²`` is small (K → 0 would otherwise cancel catastrophically).
    """
    s = -0.5 * b
    delta = 0.25 * b * b - a
    x = delta * h * h
    if abs(x) < 1e-6:
        C = 1.0 + x / 2.0 + x * x / 24.0
        S = h * (1.0 + x / 6.0 + x * x / 120.0)
        e = math.exp(s * h)
        eC, eS = e * C, e * S
    elif delta > 0:  # e^{sh}cosh(rh), e^{sh}sinh(rh)/r from the two real exponentials (no overflow)
        r = math.sqrt(delta)
        p1, p2 = math.exp((s + r) * h), math.exp((s - r) * h)
        eC, eS = 0.5 * (p1 + p2), 0.5 * (p1 - p2) / r
    else:
        r = math.sqrt(-delta)
        e = math.exp(s * h)
        eC, eS = e * math.cos(r * h), e * math.sin(r * h) / r
    E = np.array([[eC - s * eS, eS], [-a * eS, eC + s * eS]])
    g = eS  # impulse response of θ at h
    if a * h * h < 0.1 and b * h < 5.0:
        # Y(h) = Σ g_k h^(k+1)/(k+1)!, g_0 = 0, g_1 = 1, g_(k+2) = −b g_(k+1) − a g_k
        gk0, gk1 = 0.0, 1.0
        term = h  # h^(k+1)/(k+1)! for k = 0
        Y = 0.0
        for k in range(40):  # (ρh)^k / k! with ρh < 5.4: 40 terms reach rounding
            Y += gk0 * term
            gk0, gk1 = gk1, -b * gk1 - a * gk0
            term *= h / (k + 2)
    elif a * h * h < 1e-8:
        Y = (h - (1.0 - math.exp(-b * h)) / b) / b
    else:
        Y = (1.0 - (eC - s * eS)) / a
    return E, np.array([Y, g])


def _tf(A: np.ndarray, G: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """Numerator ``[0, c1, c2]`` and denominator ``[1, a1, a2]`` of ``C (zI − A)⁻¹ G``, C = [1, 0]."""
    tr = A[0, 0] + A[1, 1]
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    den = np.array([1.0, -tr, det])
    # C adj(zI − A) G = z·G0 + (A01·G1 − A11·G0)
    num = np.array([0.0, G[0], A[0, 1] * G[1] - A[1, 1] * G[0]])
    return num, den


def shift(u: FloatArray, k: int, fill: float | None = None) -> FloatArray:
    """``u(i − k)`` with ``fill`` (default: the first value, held) before the start."""
    pre = float(u[0]) if fill is None else fill
    if k <= 0:
        return u
    if k >= u.size:
        return np.full_like(u, pre)
    return np.concatenate((np.full(k, pre), u[:-k]))


def lag_modes(
    a: float, b: float, Tm: float, h: float, f: float
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]]:
    """Modal form of θ driven through a first-order motor lag ``Tm`` (unit inertia), ZOH at ``h``.

    State ``(θ, θ', τa)`` with ``θ'' = −aθ − bθ' + τa``, ``Tm τa' = u − τa``; the command switches ``f``
    seconds into each interval (fractional delay). Returns the discrete eigenvalues ``λ`` and the
    residues of the current tap (acting during ``[f, h)``) and of the older tap (during ``[0, f)``):
    ``θ(k) = Re Σ_i r_i Σ_j λ_i^(k−1−j) u(j)``. First-order complex recursions keep full precision at
    kHz rates, where the coefficients of a third-order transfer function (poles crowding 1) do not.
    """
    A = np.array([[0.0, 1.0, 0.0], [-a, -b, 1.0], [0.0, 0.0, -1.0 / Tm]])
    Bc = np.array([0.0, 0.0, 1.0 / Tm])

    def zoh3(t: float) -> tuple[FloatArray, FloatArray]:
        M = np.zeros((4, 4))
        M[:3, :3] = A * t
        M[:3, 3] = Bc * t
        E = expm(M)
        return E[:3, :3], E[:3, 3].copy()

    Ad, G = zoh3(h)
    if f == 0.0:
        G_new, G_old = G, np.zeros(3)
    else:
        A_late, G_new = zoh3(h - f)
        G_old = A_late @ zoh3(f)[1]
    lam, V = np.linalg.eig(Ad)
    cv = V[0, :]
    Vi = np.linalg.inv(V)
    lam_c = np.asarray(lam, dtype=complex)
    return lam_c, np.asarray(cv * (Vi @ G_new), dtype=complex), np.asarray(cv * (Vi @ G_old), dtype=complex)


def _modal_filter(lam: NDArray[np.complex128], res: NDArray[np.complex128], u: FloatArray) -> FloatArray:
    """``Re Σ_i res_i · (z⁻¹ / (1 − λ_i z⁻¹)) u``: the response of a modal form to ``u``, from rest.

    A complex-conjugate pair is filtered once (twice the real part); a real mode with a real recursion.
    """
    out = np.zeros(u.size)
    one = np.array([0.0, 1.0])
    for li, ri in zip(lam, res, strict=True):
        if ri == 0 or li.imag < -1e-14:
            continue
        if abs(li.imag) <= 1e-14:
            out += float(np.real(ri)) * lfilter(one, np.array([1.0, -float(np.real(li))]), u)
        else:
            out += 2.0 * np.real(ri * lfilter(one, np.array([1.0, -li]), u.astype(complex)))
    return out


def unit_responses(
    a: float,
    b: float,
    Td: float,
    Ts: float,
    tau_m: FloatArray,
    tau_d: FloatArray,
    *,
    Tm: float = 0.0,
    rest: bool = False,
    free: bool = True,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Responses of θ for a unit-inertia plant (multiply the forced part by 1/J).

    With ``rest`` the rig was at rest with no torque before the first sample (a log that starts at a
    step); otherwise the commands before the log are held at the first one and the motor lag (if any)
    starts at its steady state under it.

    Parameters
    ----------
    a, b : float
        ``K/J`` (1/s²) and ``B/J`` (1/s).
    Td : float
        Input delay of the motor command, s.
    Ts : float
        Sample time, s.
    tau_m, tau_d : (n,) arrays
        Motor and disturbance torque, N·m, held over each sample interval.
    Tm : float
        First-order motor lag time constant, s (0 = none).
    rest : bool
        Zero torque before the first sample (rest), instead of the first command held.
    free : bool
        Compute the free responses (a log fitted from rest needs none: zeros are returned).

    Returns
    -------
    forced : (n,) array
        ``J·θ`` forced by the torques from rest (rad·kg·m²).
    free0, free1 : (n,) arrays
        Free responses of θ from θ(0) = 1 rad and from θ'(0) = 1 rad/s.
    """
    Ad, G = zoh2(a, b, Ts)
    Td = max(Td, 0.0)
    kd = math.floor(Td / Ts + 1e-9)
    f = Td - kd * Ts
    if f < 1e-9 * Ts:
        f = 0.0
    if f == 0.0:
        G0, G1 = G, np.zeros(2)
    else:
        A_late, G0 = zoh2(a, b, Ts - f)
        G1 = A_late @ zoh2(a, b, f)[1]
    n0, den = _tf(Ad, G0)
    n1, _ = _tf(Ad, G1)
    nw, _ = _tf(Ad, G)
    pre = 0.0 if rest else float(tau_m[0])
    if Tm > 1e-6 * Ts:
        # the lag acts on the change from the pre-log command; the pre-log command itself is at steady state
        lam, r_new, r_old = lag_modes(a, b, Tm, Ts, f)
        v = tau_m - pre
        forced = _modal_filter(lam, r_new, shift(v, kd, 0.0))
        if f > 0.0:
            forced = forced + _modal_filter(lam, r_old, shift(v, kd + 1, 0.0))
        if pre != 0.0:
            forced = forced + lfilter(nw, den, np.full(tau_m.size, pre))
    else:
        # before the log the commands in the delay line are ``pre``; the state at k = 0 is
        # the fit's initial state, so the forced part starts from rest
        forced = lfilter(n0, den, shift(tau_m, kd, pre))
        if f > 0.0:
            forced = forced + lfilter(n1, den, shift(tau_m, kd + 1, pre))
    if np.any(tau_d != 0.0):
        forced = forced + lfilter(nw, den, tau_d)
    if not free:
        z = np.zeros(tau_m.size)
        return forced, z, z
    imp = np.zeros(tau_m.size)
    imp[0] = 1.0
    # free response C A^k x0: y0 = c·x0, y1 = c·A x0 -> numerator [y0, y1 + a1 y0]
    resp = []
    for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        y0 = e[0]
        y1 = (Ad @ e)[0]
        resp.append(lfilter(np.array([y0, y1 + den[1] * y0]), den, imp))
    return forced, resp[0], resp[1]
