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

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from cwstab.config.sensors import SensorSettings, resolved_imus
from cwstab.errors import ConfigError, SimulationError
from cwstab.fileio import atomic_write_text
from cwstab.logs import RollLog, sensor_columns
from cwstab.model import RollModel
from cwstab.sensors import SensorSuite
from cwstab.units import G0, LB_KG
from cwstab.validate import FloatArray, check_choice, check_int, check_scalar

KINDS = ("weight", "steps", "prbs", "mixed")


RANGES: dict[str, tuple[float | None, float]] = {
    "noise_deg": (0.0, 90.0),
    "bias_deg": (-90.0, 90.0),
    "quant_deg": (0.0, 90.0),
    "quant_mrad": (0.0, 1000.0),
    "saturation_deg": (0.0, 180.0),
    "weight_lb": (0.0, 1e6),  # as a scenario's weights_lb
    "motor_Nm": (0.0, 1e10),  # as a scenario's torques_Nm
}
"""Accepted range of each number of :class:`SimLogSettings` (low, high), in its unit."""
MAX_SAMPLES = 20_000_000
"""Longest simulated log, samples (``duration_s × rate_hz``; about 1 GiB of arrays)."""


@dataclass(frozen=True)
class SimLogSettings:
    """What to simulate and how the IMU measures it."""

    kind: str = "weight"
    """Test kind: one of :data:`KINDS`."""
    duration_s: float = 120.0
    """Log length, s."""
    rate_hz: float = 50.0
    """Sample rate, Hz (10–2000)."""
    noise_deg: float = 0.1
    """Standard deviation of white IMU noise on θ, degrees."""
    bias_deg: float = 0.0
    """Constant IMU bias, degrees."""
    quant_deg: float = 0.0
    """IMU quantisation step, degrees (0 = none)."""
    quant_mrad: float = 0.0
    """IMU (encoder) quantisation step, mrad (0 = none; an alternative to ``quant_deg``)."""
    start_at_step: bool = False
    """The first weight / motor step happens at the first sample (no rest recorded before it; the rig
    is at rest with no torque before the log)."""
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
        check_scalar("rate_hz", self.rate_hz, low=10.0, high=2000.0)
        for name, (low, high) in RANGES.items():
            check_scalar(name, getattr(self, name), low=low, high=high)
        lo = check_scalar("hold_s[0]", self.hold_s[0], low=0.0, low_open=True, high=86400.0)
        check_scalar("hold_s[1]", self.hold_s[1], low=lo, high=86400.0)
        check_scalar("prbs_bit_s", self.prbs_bit_s, low=0.0, low_open=True, high=86400.0)
        check_int("seed", self.seed, low=0, high=2**63 - 1)
        n = self.duration_s * self.rate_hz
        if n > MAX_SAMPLES:
            raise ConfigError(
                f"duration_s × rate_hz: expected at most {MAX_SAMPLES:.3g} samples, got {n:.3g} "
                f"(about {n * 8 * 6 / 2**30:.3g} GiB of arrays); shorten the log or lower the rate"
            )
        if self.quant_deg > 0 and self.quant_mrad > 0:
            raise ConfigError("quant_deg / quant_mrad: give one quantisation step, not both")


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
    first = t[0] if s.start_at_step else min(5.0, 0.1 * t[-1])
    if s.kind in ("weight", "mixed"):
        seg = _holds(rng, t, *s.hold_s, start=first)
        tau_d = np.where(seg % 2 == 1, s.weight_lb * LB_KG * G0 * arm_m, 0.0)
    if s.kind == "steps":
        seg = _holds(rng, t, *s.hold_s, start=first)
        tau_m = s.motor_Nm * np.array([0.0, 1.0, 0.0, -1.0])[seg % 4]
    if s.kind in ("prbs", "mixed"):
        nbits = int(t[-1] / s.prbs_bit_s) + 2
        bits = rng.integers(0, 2, nbits) * 2.0 - 1.0
        k = np.floor((t - t[0]) / s.prbs_bit_s + 1e-9).astype(int)
        tau_m = s.motor_Nm * bits[k]
        if not s.start_at_step:
            tau_m[t < min(2.0, 0.05 * t[-1])] = 0.0
    return tau_m, tau_d


def _lag_taps(model: RollModel, Ts: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int]:
    """ZOH of the state (θ, θ', τa) with a first-order motor lag: (A, B_new, B_old, Bw, kd)."""
    J, K, B, Tm = model.J, model.K, model.B, model.Tm
    A = np.array([[0.0, 1.0, 0.0], [-K / J, -B / J, 1.0 / J], [0.0, 0.0, -1.0 / Tm]])
    kd = math.floor(model.delay / Ts + 1e-9)
    f = model.delay - kd * Ts
    f = 0.0 if f < 1e-9 * Ts else f

    def step(h: float, col: FloatArray) -> tuple[FloatArray, FloatArray]:
        M = np.zeros((4, 4))
        M[:3, :3], M[:3, 3] = A * h, col * h
        E = scipy.linalg.expm(M)
        return E[:3, :3], E[:3, 3].copy()

    bu = np.array([0.0, 0.0, 1.0 / Tm])
    Ad, Gu = step(Ts, bu)
    Bw = step(Ts, np.array([0.0, 1.0 / J, 0.0]))[1]
    if f == 0.0:
        return Ad, Gu, np.zeros(3), Bw, kd
    A_late, B_new = step(Ts - f, bu)
    return Ad, B_new, A_late @ step(f, bu)[1], Bw, kd


def simulate_roll_states(
    model: RollModel,
    Ts: float,
    tau_m: FloatArray,
    tau_d: FloatArray,
    x0: tuple[float, float] = (0.0, 0.0),
    *,
    pre: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Exact sampled roll angle (rad) and rate (rad/s) for held inputs, state ``x0`` at the first sample.

    Commands before the first sample are ``pre`` (default: equal to the first one, as the fit's free
    initial state assumes); a motor lag ``model.Tm`` starts at its steady state under them.
    """
    first = float(tau_m[0]) if pre is None else pre
    n = tau_m.size
    idx = np.arange(n)
    padded = np.concatenate(([first], tau_m))

    def delayed(kd: int) -> FloatArray:
        return padded[np.clip(idx - kd, -1, None) + 1]

    if model.Tm > 0.0:
        A3, b_new, b_old, bw3, kd = _lag_taps(model, Ts)
        drive = np.outer(delayed(kd), b_new) + np.outer(delayed(kd + 1), b_old) + np.outer(tau_d, bw3)
        th3 = np.empty(n)
        om3 = np.empty(n)
        x3 = np.array([x0[0], x0[1], first])
        rows = drive.tolist()
        a3 = A3.tolist()
        for k in range(n):
            th3[k] = x3[0]
            om3[k] = x3[1]
            p, q, r = float(x3[0]), float(x3[1]), float(x3[2])
            x3 = np.array([a3[i][0] * p + a3[i][1] * q + a3[i][2] * r + rows[k][i] for i in range(3)])
        return th3, om3
    dm = model.discretize(Ts)
    A = dm.A
    a00, a01, a10, a11 = (float(v) for v in A.ravel())
    b0, b1, bw = dm.B0, dm.B1, dm.Bw
    u0 = delayed(dm.kd)
    u1 = delayed(dm.kd + 1)
    v0 = b0[0] * u0 + b1[0] * u1 + bw[0] * tau_d
    v1 = b0[1] * u0 + b1[1] * u1 + bw[1] * tau_d
    th = np.empty(n)
    om = np.empty(n)
    x, w = float(x0[0]), float(x0[1])
    v0l, v1l = v0.tolist(), v1.tolist()
    for k in range(n):
        th[k] = x
        om[k] = w
        x, w = a00 * x + a01 * w + v0l[k], a10 * x + a11 * w + v1l[k]
    return th, om


def simulate_roll(
    model: RollModel,
    Ts: float,
    tau_m: FloatArray,
    tau_d: FloatArray,
    x0: tuple[float, float] = (0.0, 0.0),
    *,
    pre: float | None = None,
) -> FloatArray:
    """Exact sampled roll angle (rad) for held inputs: the angle of :func:`simulate_roll_states`."""
    return simulate_roll_states(model, Ts, tau_m, tau_d, x0, pre=pre)[0]


def simulate_log(
    model: RollModel,
    s: SimLogSettings,
    *,
    arm_m: float = 5.5,
    name: str = "simulated",
    sensors: SensorSettings | None = None,
    imu_sigma_deg: float = 0.1,
) -> RollLog:
    """A simulated log (noise-free inputs, IMU-corrupted roll) as a :class:`RollLog`.

    ``arm_m`` is the weights' moment arm, m; ``model.Td`` must be set (the delay is simulated). A non-default
    ``sensors`` (``[sensors]``) adds every configured channel to :attr:`RollLog.sensors`, one sample per log row
    (the log's rate; each channel with its σ, bias, random walk, quantisation and latency,
    :mod:`cwstab.sensors`; ``imu_sigma_deg`` is the σ of an angle channel that gives none).
    """
    Ts = 1.0 / s.rate_hz
    n = round(s.duration_s * s.rate_hz) + 1
    t = np.asarray(Ts * np.arange(n), dtype=float)
    tau_m, tau_d = make_inputs(s, t, arm_m)
    th, om = simulate_roll_states(model, Ts, tau_m, tau_d, pre=0.0 if s.start_at_step else None)
    rng = np.random.default_rng([s.seed, 2])
    meas = th + np.deg2rad(s.bias_deg) + np.deg2rad(s.noise_deg) * rng.standard_normal(n)
    if s.quant_deg > 0 or s.quant_mrad > 0:
        q = np.deg2rad(s.quant_deg) if s.quant_deg > 0 else 1e-3 * s.quant_mrad
        meas = q * np.round(meas / q)
    if s.saturation_deg > 0:
        lim = np.deg2rad(s.saturation_deg)
        meas = np.clip(meas, -lim, lim)
    if not (np.all(np.isfinite(meas)) and np.all(np.isfinite(th))):
        bad = int(np.count_nonzero(~np.isfinite(meas)))
        raise SimulationError(
            f"simulate-log: {bad} of {n} simulated roll samples are not finite (the plant left the float range); "
            "lower weight_lb / motor_Nm or shorten the log"
        )
    channels: dict[str, FloatArray] = {}
    if sensors is not None and not sensors.is_default:
        imus = tuple(
            dataclasses.replace(m, ratio=1, rate_hz=s.rate_hz)
            for m in resolved_imus(
                dataclasses.replace(sensors, imu=tuple(dataclasses.replace(i, rate_hz=None) for i in sensors.imu)),
                Ts,
                imu_sigma_deg,
            )
        )
        suite = SensorSuite(imus, s.seed, Ts, n)
        channels = {c: ch.value for c, ch in suite.channels(th, om).items()}
    return RollLog(path=name, t=t, theta=meas, tau_m=tau_m, tau_d=tau_d, Ts=Ts, sensors=channels)


def log_csv_text(log: RollLog, *, roll_unit: str = "deg", weight_arm_m: float | None = None) -> str:
    """CSV text of a log: ``time_s, roll_deg|roll_rad, motor_torque_Nm, disturbance_torque_Nm``.

    Then one column per sensor channel of the log (``imu0_roll_rad``, ``imu0_rate_rad_s``, ``imu1_...``, SI units,
    in name order); none for a log without (today's four columns).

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
    names = sorted(log.sensors)
    extra = "".join("," + sensor_columns(c)[0] for c in names)
    lines = [f"time_s,roll_{roll_unit},motor_torque_Nm,{last}{extra}"]
    cols = [log.sensors[c] for c in names]
    lines += [
        f"{t:.9g},{r:.7g},{m:.6g},{d:.6g}" + "".join(f",{c[k]:.9g}" for c in cols)
        for k, (t, r, m, d) in enumerate(zip(log.t, roll, log.tau_m, dist, strict=True))
    ]
    return "\n".join(lines) + "\n"


def write_log(log: RollLog, path: Path | str, *, roll_unit: str = "deg", weight_arm_m: float | None = None) -> None:
    """Write :func:`log_csv_text` to ``path`` atomically."""
    atomic_write_text(Path(path), log_csv_text(log, roll_unit=roll_unit, weight_arm_m=weight_arm_m))
