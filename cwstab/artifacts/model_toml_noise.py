"""model.toml's ``[noise]`` section (the sensor noise ``identify`` measured) and the number/table checks of the reader.

Part of the one model.toml reader (:mod:`cwstab.artifacts.model_toml`, which re-exports :class:`NoiseEntry`
and :class:`NoiseValue`); a file without ``[noise]`` reads as None.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cwstab.errors import ModelError


def toml_number(v: object, where: str) -> float:
    """``v`` as a float, or a ModelError naming ``where`` (a bool or a string is not a number)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ModelError(f"{where}: expected a number, got {v!r}")
    return float(v)


def toml_table(doc: Mapping[str, Any], key: str, source: str) -> dict[str, Any]:
    """``doc[key]`` as a table (empty when absent), or a ModelError naming ``source``."""
    t = doc.get(key, {})
    if not isinstance(t, dict):
        raise ModelError(f"{source}: [{key}] must be a table")
    return t


NOISE_MAX = {"angle": math.pi / 2, "rate": 100.0, "bias": 100.0, "bias_instability": 100.0}
"""Largest value of each ``[noise]`` quantity (rad, rad/s): beyond, not a sensor's noise."""


@dataclass(frozen=True)
class NoiseValue:
    """One ``[noise]`` quantity: the value and its 95 % interval (rad or rad/s)."""

    value: float
    low: float
    high: float

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the 95 % interval."""
        return self.low <= x <= self.high


@dataclass(frozen=True)
class NoiseEntry:
    """The ``[noise]`` table of a model.toml (SI: rad, rad/s, s); None where it names no such quantity."""

    angle_sigma: NoiseValue | None = None
    """White σ of the roll angle per sample, rad."""
    angle_quantum: float | None = None
    angle_white: bool = True
    """False when identify found the angle noise correlated over a few samples (its white σ then understates)."""
    rate_sigma: NoiseValue | None = None
    """White σ of the gyro (roll rate) per sample, rad/s."""
    rate_Ts: float | None = None
    bias: NoiseValue | None = None
    bias_instability: NoiseValue | None = None
    method: str = ""


def _noise_value(t: Mapping[str, Any], key: str, ci: str, kind: str, source: str) -> NoiseValue | None:
    if key not in t:
        return None
    v = toml_number(t[key], f"{source}: noise.{key}")
    hi_max = NOISE_MAX[kind]
    signed = kind == "bias"
    if not math.isfinite(v) or abs(v) > hi_max or (not signed and not v > 0):
        want = f"a finite number within ±{hi_max:g}" if signed else f"a finite number in (0, {hi_max:g}]"
        raise ModelError(f"{source}: noise.{key}: expected {want}, got {v!r}")
    pair = t.get(ci)
    if pair is None:
        return NoiseValue(v, v, v)
    if not isinstance(pair, list) or len(pair) != 2:
        raise ModelError(f"{source}: noise.{ci}: expected [low, high], got {pair!r}")
    lo, hi = (toml_number(x, f"{source}: noise.{ci}") for x in pair)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= v <= hi and (signed or lo >= 0.0)):
        raise ModelError(f"{source}: noise.{ci}: expected finite [low, high] around {key} = {v!r}, got {pair!r}")
    return NoiseValue(v, lo, hi)


def read_noise(doc: Mapping[str, Any], source: str) -> NoiseEntry | None:
    """``[noise]`` validated (None when the file has none)."""
    if "noise" not in doc:
        return None
    t = toml_table(doc, "noise", source)
    quantum = t.get("angle_quantum_rad")
    if quantum is not None:
        quantum = toml_number(quantum, f"{source}: noise.angle_quantum_rad")
        if not (math.isfinite(quantum) and 0.0 < quantum <= math.pi):
            raise ModelError(f"{source}: noise.angle_quantum_rad: expected a number in (0, π], got {quantum!r}")
    rate_ts = t.get("rate_Ts")
    if rate_ts is not None:
        rate_ts = toml_number(rate_ts, f"{source}: noise.rate_Ts")
        if not (math.isfinite(rate_ts) and rate_ts > 0.0):
            raise ModelError(f"{source}: noise.rate_Ts: expected a finite sample time > 0 s, got {rate_ts!r}")
    white = t.get("angle_white", True)
    if not isinstance(white, bool):
        raise ModelError(f"{source}: noise.angle_white: expected true or false, got {white!r}")
    return NoiseEntry(
        angle_sigma=_noise_value(t, "angle_sigma_rad", "angle_ci95", "angle", source),
        angle_quantum=quantum,
        angle_white=white,
        rate_sigma=_noise_value(t, "rate_sigma_rad_s", "rate_ci95", "rate", source),
        rate_Ts=rate_ts,
        bias=_noise_value(t, "bias_rad_s", "bias_ci95", "bias", source),
        bias_instability=_noise_value(t, "bias_instability_rad_s", "bias_instability_ci95", "bias_instability", source),
        method=str(t.get("angle_method", "")),
    )
