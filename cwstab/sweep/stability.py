"""Is a sampled plant stable under a controller? The spectral radius of the linear closed loop, per plant.

"Unstable" in a sweep means: the closed loop of the controller's *linear* law (no saturation, no sensor
fault) on the sample's plant has an eigenvalue on or outside the unit circle. Saturation then bounds the
response to a limit cycle rather than letting it diverge, so this is the stricter, simulation-independent
verdict (the simulated metrics show what the saturated loop does). The MPC loop is
:mod:`cwstab.design.loop`'s (the constrained MPC shares it: its law is the explicit one while no bound is
active); the PID loop is built here from :class:`cwstab.controllers.pid.PID`, with its derivative average
over three differences and its first-order angle filter, the integral clamp inactive, and the ``pid_ff`` loop
from it and the MPC design's observer.
"""

from __future__ import annotations

import numpy as np

from cwstab.config import PIDSettings, Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import discretize_batch, loop_matrices, loop_structure, spectral_radii
from cwstab.simulate.batch import PlantBatch
from cwstab.validate import FloatArray


def pid_loop_matrices(pid: PIDSettings, plants: PlantBatch) -> FloatArray:
    """Stacked loop matrices (N, m, m) of the linear PID on each plant.

    State ``s = (θ, θ', τ(k−1) … τ(k−n), θf, I, e(k−1), Δe(k−1), Δe(k−2))``.
    """
    Ts = pid.Ts
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, Ts)
    n = max(dp.n, 1)
    W = np.zeros((plants.n, n + 1, 2))
    W[:, : dp.n + 1] = dp.W
    m = 2 + n + 5
    tf, ii, ep, d1, d2 = 2 + n, 3 + n, 4 + n, 5 + n, 6 + n
    a = Ts / (pid.filter_tau_s + Ts) if pid.filter_tau_s > 0 else 1.0
    u = np.eye(m)
    theta_f = (1.0 - a) * u[tf] + a * u[0]
    e = -theta_f
    integ = u[ii] + Ts * e
    de = (e - u[ep]) / Ts
    avg = (de + u[d1] + u[d2]) / 3.0
    r = pid.Kp * e + pid.Ki * integ + pid.Kd * avg
    base = np.zeros((m, m))
    base[2] = r
    for i in range(1, n):
        base[2 + i, 1 + i] = 1.0
    base[tf], base[ii], base[ep], base[d1], base[d2] = theta_f, integ, e, de, u[d1]
    M = np.repeat(base[None], plants.n, axis=0)
    M[:, :2, :2] = dp.A
    M[:, :2, :] += W[:, 0, :, None] * r[None, None, :]
    M[:, :2, 2 : 2 + n] += W[:, 1:, :].transpose(0, 2, 1)
    return M


def pidff_loop_matrices(design: EstimationMPCDesign, pid: PIDSettings, plants: PlantBatch) -> FloatArray:
    """Stacked loop matrices (N, m, m) of the linear ``pid_ff`` (PID + the observer's wind feed-forward).

    State ``s = (θ, θ', τ(k−1) … τ(k−n), x̂ (na), τf, θf, I, e(k−1), Δe(k−1), Δe(k−2))`` (na = 3 observer states,
    4 with the ramp wind model, whose rate the PID does not use); the command is
    ``τ = CO − τf⁺`` with τf⁺ the filtered estimate, the observer that of :mod:`cwstab.design.loop`.
    """
    Ts = design.Ts
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, Ts)
    nbc, kdc = design.dm.n_buffer, design.dm.kd
    n = max(dp.n, nbc, 1)
    W = np.zeros((plants.n, n + 1, 2))
    W[:, : dp.n + 1] = dp.W
    na = design.aug.n
    bi, xh, tf = 2, 2 + n, 2 + n + na
    pf, pi, pe, d1, d2 = tf + 1, tf + 2, tf + 3, tf + 4, tf + 5
    m = tf + 6
    u = np.eye(m)
    alpha = design.wind_alpha
    a_f = (1.0 - alpha) * u[tf] + alpha * u[xh + 2]
    a = Ts / (pid.filter_tau_s + Ts) if pid.filter_tau_s > 0 else 1.0
    theta_f = (1.0 - a) * u[pf] + a * u[0]
    e = -theta_f
    integ = u[pi] + Ts * e
    de = (e - u[pe]) / Ts
    avg = (de + u[d1] + u[d2]) / 3.0
    r = pid.Kp * e + pid.Ki * integ + pid.Kd * avg - a_f
    base = np.zeros((m, m))
    aug, L = design.aug, design.observer.L
    ox = slice(xh, xh + na)
    base[ox, ox] = aug.A - np.outer(L, aug.C[0])
    base[ox, 0] += L
    if kdc == 0:
        base[ox] += np.outer(aug.B0, r)
    else:
        base[ox, bi + kdc - 1] += aug.B0
    if nbc > kdc:
        base[ox, bi + kdc] += aug.B1
    base[bi] = r
    for i in range(1, n):
        base[bi + i, bi + i - 1] = 1.0
    base[tf] = a_f
    base[pf], base[pi], base[pe], base[d1], base[d2] = theta_f, integ, e, de, u[d1]
    M = np.repeat(base[None], plants.n, axis=0)
    M[:, :2, :2] = dp.A
    M[:, :2, :] += W[:, 0, :, None] * r[None, None, :]
    M[:, :2, 2 : 2 + n] += W[:, 1:, :].transpose(0, 2, 1)
    return M


def linear_radius(name: str, design: EstimationMPCDesign, settings: Settings, plants: PlantBatch) -> FloatArray:
    """Spectral radius of controller ``name``'s linear loop on each plant, (N,)."""
    if name == "pid":
        return spectral_radii(pid_loop_matrices(settings.pid, plants))
    if name == "pid_ff":
        return spectral_radii(pidff_loop_matrices(design, settings.pid, plants))
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, design.Ts)
    ls = loop_structure(design, max(dp.n, design.dm.n_buffer))
    return spectral_radii(loop_matrices(ls, dp))
