"""The defaults as text: ``cwstab config --dump`` (every setting with its unit, value and source) and design.md's
section on the defaults that scale with the plant (:func:`defaults_markdown`).

A setting is *given* (the config file sets it), *scaled* (a default of :data:`cwstab.config.scale.SCALED_KEYS`,
resolved for ``--model`` and τmax by :func:`cwstab.design.defaults.resolve_defaults`; the wing's value without a
model) or *fixed* (a default that does not depend on the plant: dimensionless, in samples, a choice, or a
physical property of the sensor or the wing).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from cwstab.config import Settings
from cwstab.config.scale import SCALED_KEYS
from cwstab.design.defaults import GridSpec, apply_defaults, resolve_defaults
from cwstab.model import RollModel
from cwstab.registry import DISTURBANCE_MODELS, structure_params

UNITS: dict[str, str] = {
    "wing.span_m": "m",
    "wing.tau_max_Nm": "N·m",
    "noise.imu_sigma_deg": "deg",
    "observer.poles": "per sample",
    "observer.Q": "rad², (rad/s)², (N·m)²[, (N·m/s)²]",
    "observer.R": "rad²",
    "observer.wind_filter_tau_s": "s",
    "observer.rate_tau_s": "s",
    "observer.bias_tau_s": "s (0: 100 control samples)",
    "mpc.Ts": "s",
    "mpc.Np": "samples",
    "mpc.q_theta": "per (1 mrad)²",
    "mpc.r_torque": "per (100 N·m)²",
    "mpc.theta_max_rad": "rad",
    "mpc.slack_penalty": "per theta_max",
    "mpc.blocks": "samples",
    "mpc.qp_iter_cap": "iterations",
    "mpc.constraint_horizon": "samples",
    "pid.Ts": "s",
    "pid.Kp": "N·m/rad",
    "pid.Ki": "N·m/(rad·s)",
    "pid.Kd": "N·m·s/rad",
    "pid.filter_tau_s": "s",
    "wind.ref_speed_kmh": "km/h",
    "wind.ref_weight_lb": "lb",
    "sim.substeps": "per sample",
    "motors.thrust_coeff": "N/(rad/s)²",
    "motors.inertia_kgm2": "kg·m²",
    "motors.torque_constant": "N·m/A",
    "motors.viscous_friction": "N·m·s/rad",
    "motors.drag_coeff": "N·m/(rad/s)²",
    "motors.resistance_ohm": "Ω",
    "motors.inductance_H": "H",
    "motors.v_max": "V",
    "motors.idle_speed_rad_s": "rad/s",
    "motors.comm_delay_s": "s",
    "safety.theta_bound_rad": "rad",
    "safety.innovation_gate_sigma": "IMU σ",
    "safety.innovation_gate_floor_rad": "rad",
    "safety.reacquire_samples": "samples",
    "safety.stale_samples": "samples",
    "safety.reading_quantum_rad": "rad",
    "safety.failure_after_s": "s",
    "safety.failure_ramp_s": "s",
    "sweep.J": "kg·m²",
    "sweep.K": "N·m/rad",
    "sweep.B": "N·m·s/rad",
    "sweep.Td": "s",
    "tune.wind_filter_tau_s": "s",
    "tune.rate_tau_s": "s",
    "tune.grid_td_samples": "samples",
}
"""The unit of each setting that has one (the others are counts, choices or dimensionless)."""


def _value(v: Any) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, complex):
        return f"{v.real:.6g}" if v.imag == 0 else f"[{v.real:.6g}, {v.imag:.6g}]"
    if isinstance(v, float):
        return f"{v:.6g}"
    return repr(v) if isinstance(v, str) else str(v)


def dump_rows(
    settings: Settings, model: RollModel | None = None, resolved: Mapping[str, tuple[Any, str]] | None = None
) -> list[tuple[str, str, str, str]]:
    """``(setting, value, unit, source)`` for every setting of ``settings`` (scaled ones resolved for ``model``).

    Without ``model`` the scaled settings show the wing's values and their rule; with it, the values the
    design of that model uses (:func:`cwstab.design.defaults.apply_defaults`). ``resolved`` maps a setting
    resolved for the plant by a later floor (the ``[tune]`` ranges, the sweep's scenarios:
    :func:`cwstab.steps.config.plant_rows`) to its ``(value, source)``, shown instead of the setting's own.

    Raises
    ------
    ConfigError
        As :func:`cwstab.design.defaults.apply_defaults` (a scaled value outside its range).
    """

    rules: dict[str, str] = {}
    shown = settings
    if model is not None:
        shown = apply_defaults(model, settings)
        explicit_ts = None if "mpc.Ts" in settings.scaled else settings.mpc.Ts
        sigma = math.radians(settings.noise.imu_sigma_deg)
        rules = {d.key: d.rule for d in resolve_defaults(model, settings.wing.tau_max_Nm, sigma, explicit_ts)[1]}
    rows: list[tuple[str, str, str, str]] = []
    for f in dataclasses.fields(Settings):
        if f.name in ("scenarios", "scaled"):
            continue
        if f.name == "sensors":  # one row per declared IMU setting (none: the paper's single angle IMU)
            for i, imu in enumerate(shown.sensors.imu):
                for key, v in imu.to_dict().items():
                    rows.append((f"sensors.imu[{i}].{key}", _value(v), "-", "fixed"))
            continue
        section = getattr(shown, f.name)
        for g in dataclasses.fields(section):
            key = f"{f.name}.{g.name}"
            if key == "observer.params":  # the structures' own settings: one row each, as in a config file
                own = {h.name for h in dataclasses.fields(section)}
                chosen = next((c.params for c in DISTURBANCE_MODELS if c.name == shown.observer.disturbance), ())
                for q in (q for q in structure_params() if q.name not in own):
                    qkey = f"observer.{q.name}"
                    if q not in chosen and qkey in settings.scaled:
                        continue  # another structure's, not set: not this design's setting
                    src = "scaled: " + rules.get(qkey, "the wing's value") if qkey in settings.scaled else "given"
                    rows.append((qkey, _value(shown.observer.param(q.name)), q.unit, src))
                continue
            if resolved is not None and key in resolved:
                value, source = resolved[key]
                rows.append((key, _value(value), UNITS.get(key, "-"), source))
                continue
            if key in settings.scaled:
                source = "scaled: " + rules.get(key, "the wing's value (give --model for the plant's)")
            elif key in SCALED_KEYS:
                source = "given (a scaled default otherwise)"
            else:
                source = "fixed"
            rows.append((key, _value(getattr(section, g.name)), UNITS.get(key, "-"), source))
    return rows


def dump_text(
    settings: Settings, model: RollModel | None = None, resolved: Mapping[str, tuple[Any, str]] | None = None
) -> str:
    """:func:`dump_rows` as aligned text lines (one setting a line)."""
    rows = [("setting", "value", "unit", "source"), *dump_rows(settings, model, resolved)]
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join(f"{a:<{w[0]}}  {b:<{w[1]}}  {c:<{w[2]}}  {d}".rstrip() for a, b, c, d in rows) + "\n"


def defaults_markdown(model: RollModel, settings: Settings, grid: GridSpec | None = None) -> str:
    """design.md's section on the defaults: each scaled setting's resolved value and its rule.

    ``settings`` are the settings *before* :func:`apply_defaults` (their ``scaled`` keys are the ones resolved).
    """
    out = ["## Defaults that scale with the plant", ""]
    if not settings.scaled:
        out.append("Every setting was given (none scaled with the plant).")
    else:
        explicit_ts = None if "mpc.Ts" in settings.scaled else settings.mpc.Ts
        p, defaults = resolve_defaults(
            model, settings.wing.tau_max_Nm, math.radians(settings.noise.imu_sigma_deg), explicit_ts
        )
        kind = "integrating: τmax·T²/J" if p.integrating else "static deflection τmax/K"
        scales = (
            f"Scales (docs/design.md): time scale T = {p.T:.4g} s ({p.T_from} = {p.T_raw:.4g} s, snapped to the "
            f"1-2-5 series × 0.5 s); angle scale θs = {p.theta:.4g} rad ({kind} = {p.theta_raw:.4g} rad; the wing's "
            f"0.0314 rad within ±12 %); J/J_wing = {p.r_J:.4g} (1 within ±12 %); τmax = {p.tau_max:.6g} N·m; "
            f"IMU σ = {p.sigma:.4g} rad. The paper's wing gives every wing value exactly."
        )
        out += [
            scales,
            "",
            "| setting | value | unit | rule |",
            "|---|---|---|---|",
        ]
        for d in defaults:
            if d.key in settings.scaled:
                out.append(f"| {d.key} | {_fmt(d.value)} | {d.unit} | {d.rule} |")
        given = [k for k in SCALED_KEYS if k not in settings.scaled]
        if given:
            out += ["", f"Given explicitly (not scaled): {', '.join(given)}."]
    if grid is not None:
        out += ["", f"Review grid: {grid.rule}."]
    return "\n".join(out) + "\n"


def _fmt(v: Any) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    if isinstance(v, complex):
        return f"{v.real:.6g}" if v.imag == 0 else f"{v.real:.6g}{v.imag:+.6g}j"
    return f"{v:.6g}"
