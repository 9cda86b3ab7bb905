"""The settings whose defaults scale with the plant (docs/design.md, "Defaults that scale with the plant").

A loaded config lists the ones it does not set in :attr:`cwstab.config.Settings.scaled`; their rules, and
:func:`cwstab.design.defaults.apply_defaults` that resolves them for a model, are in :mod:`cwstab.design.defaults`.
"""

from __future__ import annotations

from cwstab.registry import structure_params

SCALED_KEYS: tuple[str, ...] = (
    "mpc.Ts",
    "mpc.Np",
    "mpc.q_theta",
    "mpc.r_torque",
    "mpc.theta_max_rad",
    "observer.poles",
    "observer.Q",
    "observer.R",
    "observer.wind_filter_tau_s",
    *(f"observer.{p.name}" for p in structure_params() if p.per_T is not None),  # the structures' own
    "pid.Ts",
    "pid.Kp",
    "pid.Ki",
    "pid.Kd",
    "pid.filter_tau_s",
    "safety.innovation_gate_floor_rad",
    "safety.failure_after_s",
    "safety.failure_ramp_s",
)
"""The settings whose defaults scale with the plant (the others are dimensionless or physical bounds)."""
