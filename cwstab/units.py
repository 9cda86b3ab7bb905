"""Physical constants and unit conversions used across cwstab (SI inside, always)."""

from __future__ import annotations

import math

G0 = 9.80665
"""Standard gravity, m/s²."""

LB_KG = 0.45359237
"""One avoirdupois pound, kg."""

KMH_MS = 1.0 / 3.6
"""One km/h, m/s."""


def weight_torque(mass_kg: float, arm_m: float) -> float:
    """Torque of a mass hung at ``arm_m`` from the roll axis, N·m (``m·g·arm``)."""
    return mass_kg * G0 * arm_m


def lb_torque(pounds: float, arm_m: float) -> float:
    """Torque of ``pounds`` lb hung at ``arm_m`` from the roll axis, N·m."""
    return weight_torque(pounds * LB_KG, arm_m)


def deg2rad(x: float) -> float:
    """Degrees to radians."""
    return math.radians(x)
