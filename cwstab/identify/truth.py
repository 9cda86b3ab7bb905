"""Plants with dynamics the identified model lacks, for coverage studies under model error.

``J θ'' = −K θ − B θ' − G sin θ − Fc tanh(θ'/v0) + τm(t − Td)`` integrated by RK4 (4 sub-steps per sample,
torque held over each sample), optionally seen through a first-order sensor pole ``τs`` (a third pole) and
with coloured AR(1) measurement noise. Used by ``bench/bench_identify_coverage.py`` and the identify tests;
independent of the fit's simulator (:mod:`cwstab.identify.sim`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cwstab.logs import RollLog
from cwstab.validate import FloatArray

ERROR_KINDS = ("coulomb", "third_pole", "sin", "coloured")
"""The model errors of the coverage study."""


@dataclass(frozen=True)
class Truth:
    """A plant and what it adds to the linear model (SI units; zeros = the linear model itself)."""

    J: float = 0.02
    K: float = 0.09
    B: float = 0.006
    Td: float = 0.046
    Fc: float = 0.0
    """Coulomb friction, N·m (smoothed over ``v0``)."""
    v0: float = 1e-3
    """Velocity scale of the smoothed friction, rad/s."""
    G: float = 0.0
    """Coefficient of an extra ``G sin θ`` restoring torque, N·m."""
    tau_s: float = 0.0
    """Time constant of a first-order sensor pole, s (0 = none)."""


def step_input(n: int, Ts: float, amp: float, hold_s: float, *, seed: int = 0) -> FloatArray:
    """Steps 0 → +amp → 0 → −amp … with holds of ``hold_s`` (±30 %, seeded), switched on at the first sample."""
    rng = np.random.default_rng(seed)
    u = np.zeros(n)
    levels = (amp, 0.0, -amp, 0.0)
    i, k = 0, 0
    while i < n:
        m = max(1, round(hold_s * rng.uniform(0.7, 1.3) / Ts))
        u[i : i + m] = levels[k % 4]
        i += m
        k += 1
    return u


def simulate(tr: Truth, u: FloatArray, Ts: float, *, substeps: int = 4) -> FloatArray:
    """Noise-free measured roll of ``tr`` driven by the motor torque ``u`` (held per sample), from rest, rad."""
    kd = math.floor(tr.Td / Ts + 1e-9)
    frac = tr.Td - kd * Ts
    ud = np.concatenate((np.zeros(kd + 1), u))
    h = Ts / substeps

    def acc(th: float, om: float, tau: float) -> float:
        fr = tr.Fc * math.tanh(om / tr.v0) if tr.Fc else 0.0
        return (tau - tr.K * th - tr.B * om - tr.G * math.sin(th) - fr) / tr.J

    th, om, s = 0.0, 0.0, 0.0
    out = np.empty(u.size)
    for k in range(u.size):
        out[k] = s if tr.tau_s > 0 else th
        new, old = float(ud[k + 1]), float(ud[k])  # u(k − kd) and u(k − kd − 1)
        for j in range(substeps):
            tau = old if j * h < frac - 1e-15 else new
            k1t, k1o = om, acc(th, om, tau)
            k2t, k2o = om + 0.5 * h * k1o, acc(th + 0.5 * h * k1t, om + 0.5 * h * k1o, tau)
            k3t, k3o = om + 0.5 * h * k2o, acc(th + 0.5 * h * k2t, om + 0.5 * h * k2o, tau)
            k4t, k4o = om + h * k3o, acc(th + h * k3t, om + h * k3o, tau)
            th_next = th + h / 6.0 * (k1t + 2 * k2t + 2 * k3t + k4t)
            om += h / 6.0 * (k1o + 2 * k2o + 2 * k3o + k4o)
            if tr.tau_s > 0:
                s += h / tr.tau_s * (0.5 * (th + th_next) - s)
            th = th_next
    return out


def noise(n: int, sigma: float, rho: float, rng: np.random.Generator) -> FloatArray:
    """AR(1) noise of stationary σ ``sigma`` and lag-one correlation ``rho`` (0 = white)."""
    e = rng.standard_normal(n) * sigma * math.sqrt(1.0 - rho * rho)
    if rho == 0.0:
        return e
    from scipy.signal import lfilter

    x = lfilter([1.0], [1.0, -rho], e)
    x[0] = e[0] / math.sqrt(1.0 - rho * rho)  # start in the stationary law (approximately)
    return np.asarray(x, dtype=float)


def make_log(theta: FloatArray, u: FloatArray, Ts: float, name: str = "truth.csv", quant: float = 0.0) -> RollLog:
    """A :class:`RollLog` of a measured roll ``theta`` (quantised to ``quant`` rad when > 0) and torque ``u``."""
    y = np.round(theta / quant) * quant if quant > 0 else theta
    t = Ts * np.arange(u.size, dtype=float)
    return RollLog(name, t, np.asarray(y, dtype=float), u, np.zeros(u.size), Ts)


STRENGTHS: dict[str, tuple[float, float, float]] = {
    "coulomb": (0.05, 0.1, 0.2),
    "third_pole": (0.01, 0.03, 0.06),
    "sin": (0.5, 1.0, 2.0),
    "coloured": (0.9, 0.97, 0.99),
}
"""Per model error, three strengths: Coulomb friction as a fraction of the step torque; the sensor pole's time
constant, s; the ``G sin θ`` coefficient as a multiple of K; the AR(1) lag-one correlation of the noise."""


@dataclass(frozen=True)
class CoverageCase:
    """One model error at one strength on the simulated rig (J 0.02, K 0.09, B 0.006, Td 46 ms), 200 Hz, 40 s."""

    kind: str
    strength: float
    rate_hz: float = 200.0
    duration_s: float = 40.0
    amp: float = 0.027
    """Step torque, N·m (static deflection 0.3 rad)."""
    sigma: float = 1e-3
    """Measurement noise σ, rad."""

    def truth(self) -> Truth:
        """The plant of this case."""
        if self.kind == "coulomb":
            return Truth(Fc=self.strength * self.amp)
        if self.kind == "third_pole":
            return Truth(tau_s=self.strength)
        if self.kind == "sin":
            return Truth(G=self.strength * Truth().K)
        return Truth()

    def noise_free(self) -> tuple[FloatArray, FloatArray, float]:
        """``(θ, u, Ts)``: the noise-free roll and the torque (the same input for every seed)."""
        Ts = 1.0 / self.rate_hz
        n = round(self.duration_s * self.rate_hz) + 1
        u = step_input(n, Ts, self.amp, 6.0, seed=7)
        return simulate(self.truth(), u, Ts), u, Ts

    def log(self, theta: FloatArray, u: FloatArray, Ts: float, seed: int) -> RollLog:
        """A noisy log of this case (white, or AR(1) for ``coloured``)."""
        rng = np.random.default_rng(seed)
        rho = self.strength if self.kind == "coloured" else 0.0
        return make_log(theta + noise(u.size, self.sigma, rho, rng), u, Ts, name=f"{self.kind}_{seed}.csv")


def coverage(case: CoverageCase, seeds: range) -> dict[str, object]:
    """Fit the noise-free log (the best linear fit: the target) and every seed's noisy log; count how often the
    95 % intervals of J and K hold the target. Returns the counts, the target and the mean interval widths."""
    from cwstab.identify import IdentSettings, identify

    theta, u, Ts = case.noise_free()
    s = IdentSettings(lag="off")
    best = identify([make_log(theta, u, Ts, name="noise_free.csv")], s).model
    hits = {"J": 0, "K": 0}
    width = {"J": 0.0, "K": 0.0}
    methods: set[str] = set()
    for seed in seeds:
        r = identify([case.log(theta, u, Ts, seed)], s)
        methods.add(str(r.uncertainty.get("method", "")))
        for name in ("J", "K"):
            p = r.param(name)
            target = float(getattr(best, name))
            hits[name] += int(p.low <= target <= p.high)
            width[name] += (p.high - p.low) / max(abs(target), 1e-300) / len(seeds)
    return {"hits": hits, "n": len(seeds), "best": best, "width": width, "methods": sorted(methods)}
