"""The ``[sensors]`` section: the IMUs the simulator measures the wing with, and the columns their logs hold.

A config declares one or two IMUs as ``[[sensors.imu]]`` tables (docs/cli.md, docs/simulation.md)::

    [[sensors.imu]]
    channels = ["angle", "rate"]     # "angle" (roll angle) and/or "rate" (gyro roll rate)
    rate_hz = 100.0                  # sample rate, a multiple of the control rate 1/mpc.Ts (default: the control rate)
    angle_sigma_deg = 0.1            # white noise per sample on the angle (default: [noise] imu_sigma_deg)
    rate_sigma_deg_s = 0.2           # white noise per sample on the rate
    rate_bias_deg_s = 0.5            # constant gyro bias
    rate_bias_walk_deg_s_sqrt_s = 0.01  # gyro bias random walk, (°/s)/√s
    angle_quant_deg = 0.0            # quantisation steps (0 = none)
    rate_quant_deg_s = 0.0
    latency_s = 0.0                  # each sample reports the motion latency_s earlier

No ``[sensors]`` section (``SensorSettings()``, ``imu = ()``) is the paper's configuration: one IMU, the angle
only, at the control rate, with the σ of ``[noise] imu_sigma_deg`` — today's simulation, bit for bit.
:func:`resolved_imus` gives the IMUs a run uses (the default spelled out). Re-exported by :mod:`cwstab.config`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from cwstab.errors import ConfigError
from cwstab.validate import check_scalar

CHANNELS = ("angle", "rate")
"""The channels an IMU can have: the roll angle (rad) and the gyro's roll rate (rad/s)."""
MAX_IMUS = 2
"""The most IMUs a config may declare (the paper's rig: one near each wingtip)."""
MAX_RATE_HZ = 10_000.0
"""Highest IMU sample rate, Hz."""
MAX_LATENCY_S = 1.0
"""Longest sensor latency, s."""


@dataclass(frozen=True)
class ImuSettings:
    """One IMU: its channels, sample rate and error model (units in the names; see the module docstring)."""

    channels: tuple[str, ...] = ("angle",)
    """Measured channels, a non-empty subset of :data:`CHANNELS`."""
    rate_hz: float | None = None
    """Sample rate, Hz, an integer multiple of the control rate ``1/mpc.Ts`` (``None``: the control rate)."""
    angle_sigma_deg: float | None = None
    """White-noise σ per sample of the angle channel, deg, > 0 (``None``: ``[noise] imu_sigma_deg``)."""
    rate_sigma_deg_s: float = 0.1
    """White-noise σ per sample of the rate channel, deg/s, > 0."""
    rate_bias_deg_s: float = 0.0
    """Constant bias of the rate channel, deg/s."""
    rate_bias_walk_deg_s_sqrt_s: float = 0.0
    """Random walk of the gyro bias, (deg/s)/√s: the bias moves by N(0, (w·√dt)²) per sample of dt s."""
    angle_quant_deg: float = 0.0
    """Quantisation step of the angle, deg (0 = none)."""
    rate_quant_deg_s: float = 0.0
    """Quantisation step of the rate, deg/s (0 = none)."""
    latency_s: float = 0.0
    """Latency, s: the sample at t reports the motion at t − latency_s (the wing is at rest before t = 0)."""
    name: str = field(default="", compare=False)
    """Prefix of the error messages (``sensors.imu[0]``); set by the loader."""

    def __post_init__(self) -> None:
        p = self.name or "sensors.imu"
        if not isinstance(self.channels, tuple) or not self.channels:
            raise ConfigError(f"{p}.channels: expected a non-empty list of {', '.join(map(repr, CHANNELS))}")
        for i, c in enumerate(self.channels):
            if c not in CHANNELS:
                raise ConfigError(f"{p}.channels[{i}]: expected one of {', '.join(map(repr, CHANNELS))}, got {c!r}")
        if len(set(self.channels)) != len(self.channels):
            raise ConfigError(f"{p}.channels: a channel is listed twice ({list(self.channels)})")
        if self.rate_hz is not None:
            check_scalar(f"{p}.rate_hz", self.rate_hz, low=0.0, low_open=True, high=MAX_RATE_HZ)
        if self.angle_sigma_deg is not None:
            check_scalar(f"{p}.angle_sigma_deg", self.angle_sigma_deg, low=0.0, low_open=True, high=90.0)
        check_scalar(f"{p}.rate_sigma_deg_s", self.rate_sigma_deg_s, low=0.0, low_open=True, high=1e4)
        check_scalar(f"{p}.rate_bias_deg_s", self.rate_bias_deg_s, low=-1e4, high=1e4)
        check_scalar(f"{p}.rate_bias_walk_deg_s_sqrt_s", self.rate_bias_walk_deg_s_sqrt_s, low=0.0, high=1e4)
        check_scalar(f"{p}.angle_quant_deg", self.angle_quant_deg, low=0.0, high=90.0)
        check_scalar(f"{p}.rate_quant_deg_s", self.rate_quant_deg_s, low=0.0, high=1e4)
        check_scalar(f"{p}.latency_s", self.latency_s, low=0.0, high=MAX_LATENCY_S)

    def to_dict(self) -> dict[str, Any]:
        """The TOML table of this IMU (unset keys and the message prefix left out)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "name" or v is None:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


@dataclass(frozen=True)
class SensorSettings:
    """The IMUs of the vehicle (``[[sensors.imu]]``); empty = the paper's single angle IMU (see the module)."""

    imu: tuple[ImuSettings, ...] = ()
    """The declared IMUs (at most :data:`MAX_IMUS`)."""

    def __post_init__(self) -> None:
        if len(self.imu) > MAX_IMUS:
            raise ConfigError(f"sensors.imu: expected at most {MAX_IMUS} IMUs, got {len(self.imu)}")
        if self.imu and not any("angle" in m.channels for m in self.imu):
            raise ConfigError(
                "sensors.imu: expected at least one IMU with an 'angle' channel (the controllers read the roll angle)"
            )

    @property
    def is_default(self) -> bool:
        """No IMU declared: the paper's configuration."""
        return not self.imu


@dataclass(frozen=True)
class ResolvedImu:
    """An IMU as a run uses it: every value given, in SI units (rad, rad/s, Hz, s)."""

    index: int
    channels: tuple[str, ...]
    rate_hz: float
    ratio: int
    """Samples per control period (``rate_hz · Ts``)."""
    angle_sigma: float
    rate_sigma: float
    rate_bias: float
    bias_walk: float
    angle_quant: float
    rate_quant: float
    latency_s: float

    @property
    def prefix(self) -> str:
        """Channel-name prefix, ``imu0`` / ``imu1``."""
        return f"imu{self.index}"


def sensors_from_mapping(value: Any) -> SensorSettings:
    """Build :class:`SensorSettings` from the parsed ``[sensors]`` table (errors name ``sensors.imu[i].key``)."""
    if not isinstance(value, dict):
        raise ConfigError("sensors: expected a [sensors] table")
    for key in value:
        if key != "imu":
            raise ConfigError(f"sensors.{key}: unknown setting (expected imu, as [[sensors.imu]] tables)")
    tables = value.get("imu", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ConfigError("sensors.imu: expected [[sensors.imu]] tables")
    if not tables:
        raise ConfigError("sensors.imu: expected one or two [[sensors.imu]] tables, got none")
    known = {f.name for f in fields(ImuSettings)} - {"name"}
    floats = known - {"channels"}
    out = []
    for i, table in enumerate(tables):
        p = f"sensors.imu[{i}]"
        kwargs: dict[str, Any] = {"name": p}
        for key, v in table.items():
            if key not in known:
                raise ConfigError(f"{p}.{key}: unknown setting (expected one of {', '.join(sorted(known))})")
            if key == "channels":
                if not isinstance(v, list) or not all(isinstance(c, str) for c in v):
                    raise ConfigError(f"{p}.channels: expected a list of strings, got {v!r}")
                kwargs[key] = tuple(v)
            elif key in floats:
                kwargs[key] = check_scalar(f"{p}.{key}", v)
        out.append(ImuSettings(**kwargs))
    return SensorSettings(imu=tuple(out))


def resolved_imus(sensors: SensorSettings, Ts: float, imu_sigma_deg: float) -> tuple[ResolvedImu, ...]:
    """The IMUs of a run at control sample time ``Ts`` (s), the default spelled out.

    ``imu_sigma_deg`` is ``[noise] imu_sigma_deg``, the σ of an angle channel that gives none.

    Raises
    ------
    ConfigError
        A rate that is not an integer multiple of the control rate ``1/Ts`` (naming ``sensors.imu[i].rate_hz``).
    """
    imus = sensors.imu or (ImuSettings(),)
    out = []
    for i, m in enumerate(imus):
        rate = 1.0 / Ts if m.rate_hz is None else float(m.rate_hz)
        r = rate * Ts
        ratio = round(r)
        if ratio < 1 or abs(r - ratio) > 1e-9 * max(1.0, r):
            raise ConfigError(
                f"sensors.imu[{i}].rate_hz: expected an integer multiple of the control rate {1.0 / Ts:g} Hz "
                f"(1/mpc.Ts), got {rate:g} Hz"
            )
        sig = imu_sigma_deg if m.angle_sigma_deg is None else m.angle_sigma_deg
        out.append(
            ResolvedImu(
                index=i,
                channels=m.channels,
                rate_hz=ratio / Ts,
                ratio=ratio,
                angle_sigma=math.radians(sig),
                rate_sigma=math.radians(m.rate_sigma_deg_s),
                rate_bias=math.radians(m.rate_bias_deg_s),
                bias_walk=math.radians(m.rate_bias_walk_deg_s_sqrt_s),
                angle_quant=math.radians(m.angle_quant_deg),
                rate_quant=math.radians(m.rate_quant_deg_s),
                latency_s=float(m.latency_s),
            )
        )
    return tuple(out)


def channel_names(sensors: SensorSettings) -> tuple[str, ...]:
    """The configured channels, ``imu0.angle``, ``imu0.rate``, ``imu1.angle`` ... (default: ``imu0.angle``)."""
    imus = sensors.imu or (ImuSettings(),)
    return tuple(f"imu{i}.{c}" for i, m in enumerate(imus) for c in m.channels)
