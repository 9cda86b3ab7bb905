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
from cwstab.design.loop import (
    add_buffer_rows,
    add_observer_rows,
    discretize_batch,
    loop_matrices,
    loop_structure,
    spectral_radii,
    with_plant_rows,
)
from cwstab.simulate.batch import PlantBatch
from cwstab.validate import FloatArray


def _taps(plants: PlantBatch, Ts: float, n_min: int) -> tuple[FloatArray, FloatArray, int]:
    """The plants at ``Ts``: A (N, 2, 2), taps W (N, n + 1, 2) zero-padded to a buffer of ``n = max(needed, n_min)``."""
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, Ts)
    n = max(dp.n, n_min)
    W = np.zeros((plants.n, n + 1, 2))
    W[:, : dp.n + 1] = dp.W
    return dp.A, W, n


def _pid_rows(pid: PIDSettings, Ts: float, u: FloatArray, pf: int) -> tuple[tuple[FloatArray, ...], FloatArray]:
    """The linear PID's rows on the loop state's unit rows ``u``, its states (θf, I, e(k−1), Δe(k−1), Δe(k−2)) from
    index ``pf`` on: the five rows of those states, and the output CO as a row."""
    pi, pe, d1, d2 = pf + 1, pf + 2, pf + 3, pf + 4
    a = Ts / (pid.filter_tau_s + Ts) if pid.filter_tau_s > 0 else 1.0
    theta_f = (1.0 - a) * u[pf] + a * u[0]
    e = -theta_f
    integ = u[pi] + Ts * e
    de = (e - u[pe]) / Ts
    avg = (de + u[d1] + u[d2]) / 3.0
    co = pid.Kp * e + pid.Ki * integ + pid.Kd * avg
    return (theta_f, integ, e, de, u[d1]), co


def pid_loop_matrices(pid: PIDSettings, plants: PlantBatch) -> FloatArray:
    """Stacked loop matrices (N, m, m) of the linear PID on each plant.

    State ``s = (θ, θ', τ(k−1) … τ(k−n), θf, I, e(k−1), Δe(k−1), Δe(k−2))``.
    """
    Ts = pid.Ts
    A, W, n = _taps(plants, Ts, 1)
    m = 2 + n + 5
    tf = 2 + n
    rows, r = _pid_rows(pid, Ts, np.eye(m), tf)
    base = np.zeros((m, m))
    add_buffer_rows(base, r, 2, n)
    base[tf : tf + 5] = rows
    return with_plant_rows(base, r, A, W)


def pidff_loop_matrices(design: EstimationMPCDesign, pid: PIDSettings, plants: PlantBatch) -> FloatArray:
    """Stacked loop matrices (N, m, m) of the linear ``pid_ff`` (PID + the observer's wind feed-forward).

    State ``s = (θ, θ', τ(k−1) … τ(k−n), x̂ (na), τf, θf, I, e(k−1), Δe(k−1), Δe(k−2))`` (na = 3 observer states,
    4 with the ramp wind model, whose rate the PID does not use); the command is
    ``τ = CO − τf⁺`` with τf⁺ the filtered estimate, the observer that of :mod:`cwstab.design.loop`.
    """
    Ts = design.Ts
    A, W, n = _taps(plants, Ts, max(design.dm.n_buffer, 1))
    na = design.aug.n
    bi, xh, tf = 2, 2 + n, 2 + n + na
    m = tf + 6
    u = np.eye(m)
    alpha = design.wind_alpha
    a_f = (1.0 - alpha) * u[tf] + alpha * u[xh + 2]
    rows, co = _pid_rows(pid, Ts, u, tf + 1)
    r = co - a_f
    base = np.zeros((m, m))
    add_observer_rows(base, design, r, bi, xh)
    add_buffer_rows(base, r, bi, n)
    base[tf] = a_f
    base[tf + 1 : tf + 6] = rows
    return with_plant_rows(base, r, A, W)


def linear_radius(name: str, design: EstimationMPCDesign, settings: Settings, plants: PlantBatch) -> FloatArray:
    """Spectral radius of controller ``name``'s linear loop on each plant, (N,)."""
    if name == "pid":
        return spectral_radii(pid_loop_matrices(settings.pid, plants))
    if name == "pid_ff":
        return spectral_radii(pidff_loop_matrices(design, settings.pid, plants))
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, design.Ts)
    ls = loop_structure(design, max(dp.n, design.dm.n_buffer))
    return spectral_radii(loop_matrices(ls, dp))
