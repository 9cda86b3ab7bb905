"""Realistic test logs from a chosen model: the generator behind ``cwstab simulate-log``.

The plant is simulated **open loop** (motors commanded directly, no controller) and exactly:
the inputs are held between samples, and the model is discretised by
:meth:`cwstab.model.RollModel.discretize`, which applies the true fractional delay, then stepped
sample by sample (an implementation independent of the fit's vectorised simulator, so the
two check each other). The IMU adds white noise, a constant bias and quantisation, and may
clip at a saturation limit.

Test kinds: ``weight`` (a weight put on and taken off a wingtip, motors idle), ``steps``
(motor steps 0 → +A → 0 → −A ... with seeded hold times), ``prbs`` (a random binary ±A
sequence on a bit-time grid) and ``mixed`` (weights and PRBS together).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cwstab.errors import ConfigError
from cwstab.fileio import atomic_write_text
from cwstab.logs import RollLog
from cwstab.model import RollModel
from cwstab.units import G0, LB_KG
from cwstab.validate import FloatArray, check_choice, check_int, check_scalar

KINDS = ("weight", "steps", "prbs", "mixed")


@dataclass(frozen=True)
class SimLogSettings:
    """What to simulate and how the IMU measures it."""

    kind: str = "weight"
    """Test kind: one of :data:`KINDS`."""
    duration_s: float = 120.0
    """Log length, s."""
    rate_hz: float = 50.0
    """Sample rate, Hz (10–200)."""
    noise_deg: float = 0.1
    """Standard deviation of white IMU noise on θ, degrees."""
    bias_deg: float = 0.0
    """Constant IMU bias, degrees."""
    quant_deg: float = 0.0
    """IMU quantisation step, degrees (0 = none)."""
    saturation_deg: float = 0.0
    """IMU range ±limit, degrees (0 = none)."""
    weight_lb: float = 15.0
    """Weight put on the wingtip, lb (weight and mixed tests)."""
    motor_Nm: float = 400.0
    """Motor step / PRBS amplitude, N·m."""
    hold_s: tuple[float, float] = (8.0, 15.0)
    """Range of hold times of weights and motor steps, s (seeded uniform)."""
    prbs_bit_s: float = 1.0
    """PRBS bit time, s."""
    seed: int = 0
    """Seed of the input sequence and the noise."""

    def __post_init__(self) -> None:
        check_choice("kind", self.kind, KINDS)
        check_scalar("duration_s", self.duration_s, low=0.0, low_open=True, high=86400.0)
        check_scalar("rate_hz", self.rate_hz, low=10.0, high=200.0)
        for name in ("noise_deg", "bias_deg", "quant_deg", "saturation_deg", "weight_lb", "motor_Nm"):
            check_scalar(name, getattr(self, name), low=None if name == "bias_deg" else 0.0)
        lo = check_scalar("hold_s[0]", self.hold_s[0], low=0.0, low_open=True)
        check_scalar("hold_s[1]", self.hold_s[1], low=lo)
        check_scalar("prbs_bit_s", self.prbs_bit_s, low=0.0, low_open=True)
        check_int("seed", self.seed, low=0)


def _holds(rng: np.random.Generator, t: FloatArray, lo: float, hi: float, start: float) -> NDArray[np.int_]:
    """Index of the hold segment each sample falls in (segments of seeded lengths after ``start``)."""
    edges = [start]
    while edges[-1] < t[-1]:
        edges.append(edges[-1] + rng.uniform(lo, hi))
    return np.asarray(np.searchsorted(np.array(edges), t, side="right"), dtype=int)


def make_inputs(s: SimLogSettings, t: FloatArray, arm_m: float) -> tuple[FloatArray, FloatArray]:
    """Motor command and known disturbance torque (N·m) at the sample times ``t`` (s)."""
    rng = np.random.default_rng([s.seed, 1])
    tau_m = np.zeros_like(t)
    tau_d = np.zeros_like(t)
    if s.kind in ("weight", "mixed"):
        seg = _holds(rng, t, *s.hold_s, start=min(5.0, 0.1 * t[-1]))
        tau_d = np.where(seg % 2 == 1, s.weight_lb * LB_KG * G0 * arm_m, 0.0)
    if s.kind == "steps":
        seg = _holds(rng, t, *s.hold_s, start=min(5.0, 0.1 * t[-1]))
        tau_m = s.motor_Nm * np.array([0.0, 1.0, 0.0, -1.0])[seg % 4]
    if s.kind in ("prbs", "mixed"):
        nbits = int(t[-1] / s.prbs_bit_s) + 2
        bits = rng.integers(0, 2, nbits) * 2.0 - 1.0
        k = np.floor((t - t[0]) / s.prbs_bit_s + 1e-9).astype(int)
        tau_m = s.motor_Nm * bits[k]
        tau_m[t < min(2.0, 0.05 * t[-1])] = 0.0
    return tau_m, tau_d


def simulate_roll(
    model: RollModel, Ts: float, tau_m: FloatArray, tau_d: FloatArray, x0: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """Exact sampled roll angle (rad) for held inputs, state ``x0`` at the first sample.

    Commands before the first sample are taken equal to the first one (as the fit assumes).
    """
    dm = model.discretize(Ts)
    A = dm.A
    a00, a01, a10, a11 = (float(v) for v in A.ravel())
    b0, b1, bw = dm.B0, dm.B1, dm.Bw
    n = tau_m.size
    idx = np.arange(n)
    u0 = tau_m[np.clip(idx - dm.kd, 0, None)]
    u1 = tau_m[np.clip(idx - dm.kd - 1, 0, None)]
    v0 = b0[0] * u0 + b1[0] * u1 + bw[0] * tau_d
    v1 = b0[1] * u0 + b1[1] * u1 + bw[1] * tau_d
    th = np.empty(n)
    x, w = float(x0[0]), float(x0[1])
    v0l, v1l = v0.tolist(), v1.tolist()
    for k in range(n):
        th[k] = x
        x, w = a00 * x + a01 * w + v0l[k], a10 * x + a11 * w + v1l[k]
    return th


def simulate_log(model: RollModel, s: SimLogSettings, *, arm_m: float = 5.5, name: str = "simulated") -> RollLog:
    """A simulated log (noise-free inputs, IMU-corrupted roll) as a :class:`RollLog`.

    ``arm_m`` is the weights' moment arm, m; ``model.Td`` must be set (the delay is simulated).
    """
    Ts = 1.0 / s.rate_hz
    n = round(s.duration_s * s.rate_hz) + 1
    t = np.asarray(Ts * np.arange(n), dtype=float)
    tau_m, tau_d = make_inputs(s, t, arm_m)
    th = simulate_roll(model, Ts, tau_m, tau_d)
    rng = np.random.default_rng([s.seed, 2])
    meas = th + np.deg2rad(s.bias_deg) + np.deg2rad(s.noise_deg) * rng.standard_normal(n)
    if s.quant_deg > 0:
        q = np.deg2rad(s.quant_deg)
        meas = q * np.round(meas / q)
    if s.saturation_deg > 0:
        lim = np.deg2rad(s.saturation_deg)
        meas = np.clip(meas, -lim, lim)
    return RollLog(path=name, t=t, theta=meas, tau_m=tau_m, tau_d=tau_d, Ts=Ts)


def log_csv_text(log: RollLog, *, roll_unit: str = "deg", weight_arm_m: float | None = None) -> str:
    """CSV text of a log: ``time_s, roll_deg|roll_rad, motor_torque_Nm, disturbance_torque_Nm``.

    With ``weight_arm_m`` the disturbance is written as a ``weight_lb`` column instead.
    """
    check_choice("roll_unit", roll_unit, ("deg", "rad"))
    roll = np.rad2deg(log.theta) if roll_unit == "deg" else log.theta
    if weight_arm_m is not None:
        if weight_arm_m <= 0:
            raise ConfigError(f"weight arm: expected > 0 m, got {weight_arm_m:g}")
        last, dist = "weight_lb", log.tau_d / (LB_KG * G0 * weight_arm_m)
    else:
        last, dist = "disturbance_torque_Nm", log.tau_d
    lines = [f"time_s,roll_{roll_unit},motor_torque_Nm,{last}"]
    lines += [f"{t:.9g},{r:.7g},{m:.6g},{d:.6g}" for t, r, m, d in zip(log.t, roll, log.tau_m, dist, strict=True)]
    return "\n".join(lines) + "\n"


def write_log(log: RollLog, path: Path | str, *, roll_unit: str = "deg", weight_arm_m: float | None = None) -> None:
    """Write :func:`log_csv_text` to ``path`` atomically."""
    atomic_write_text(Path(path), log_csv_text(log, roll_unit=roll_unit, weight_arm_m=weight_arm_m))
