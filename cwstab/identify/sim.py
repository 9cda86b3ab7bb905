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


def shift(u: FloatArray, k: int) -> FloatArray:
    """``u(i − k)`` with the first value held before the start."""
    if k <= 0:
        return u
    if k >= u.size:
        return np.full_like(u, u[0])
    return np.concatenate((np.full(k, u[0]), u[:-k]))


def unit_responses(
    a: float, b: float, Td: float, Ts: float, tau_m: FloatArray, tau_d: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Responses of θ for a unit-inertia plant (multiply the forced part by 1/J).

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
    um = shift(tau_m, kd)
    # before the log the commands in the delay line are the first one; the state at k = 0 is
    # the fit's initial state, so the forced part starts from rest
    forced = lfilter(n0, den, um)
    if f > 0.0:
        forced = forced + lfilter(n1, den, shift(tau_m, kd + 1))
    forced = forced + lfilter(nw, den, tau_d)
    imp = np.zeros(tau_m.size)
    imp[0] = 1.0
    # free response C A^k x0: y0 = c·x0, y1 = c·A x0 -> numerator [y0, y1 + a1 y0]
    free = []
    for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        y0 = e[0]
        y1 = (Ad @ e)[0]
        free.append(lfilter(np.array([y0, y1 + den[1] * y0]), den, imp))
    return forced, free[0], free[1]
