"""The search space of ``cwstab tune`` in the plant's own scale (docs/tune.md, "The space scales with the plant").

A ``[tune]`` key of :data:`PLANT_KEYS` that the config file does not set is *scaled*: :func:`plant_tune`
replaces the wing's range by the same range relative to the plant's resolved default
(:func:`cwstab.design.defaults.resolve_defaults`). Every rule is the wing's range times the ratio of the
plant's default to the wing's, so on the paper's wing (and a re-identified wing, whose defaults are the
wing's) the ranges are the wing's numbers exactly:

* weights and covariances (``q_theta``, ``r_torque``, ``kalman_q_tau``, ``kalman_r``): the wing's range times
  ``default / wing default`` (``r_torque`` [0.1, 30] is [0.1, 30] × the plant's default r_torque, log);
* ``kalman_q_rate`` ((N·m/s)²): times the ``kalman_q_tau`` ratio over ``(T/0.5 s)²``;
* ``poles`` (per sample): the wing's [0.3, 0.95] as continuous-time multiples of the plant's default poles,
  ``z ↦ z^e`` with ``e = ln(default pole)/ln(wing pole)`` (the default's Ts/T and speed-up);
* times (``wind_filter_tau_s``, ``rate_tau_s``): times ``default / wing default`` (0.6 T and 4 T);
* ``Np`` (samples): the wing's horizon 1 … 12 T in samples of the design's Ts, ``[5, 60] × (T/Ts)/5``;
* ``grid_td_samples``: 10 % of the plant's delay in samples (the wing's 1 sample), at least 0.1 sample;
* ``ensemble_scenario``: the plant's reference step (``step_50pct``) off the paper's wing.

An explicit ``[tune]`` value keeps its meaning (absolute, in the unit of :class:`cwstab.config.TuneSettings`);
``TuneSettings()`` built in code is the wing's, explicit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cwstab.config import Settings, TuneSettings
from cwstab.config.control import MPCSettings, ObserverSettings
from cwstab.design.defaults import PlantScales, resolve_defaults, snap_near
from cwstab.errors import ConfigError
from cwstab.fileio import read_toml
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import STEP, WING_STEP, is_paper_wing

RANGE_KEYS = (
    "Np",
    "q_theta",
    "r_torque",
    "poles",
    "kalman_q_tau",
    "kalman_r",
    "wind_filter_tau_s",
    "rate_tau_s",
    "kalman_q_rate",
)
"""The ``[tune]`` ranges that scale with the plant (``terminal_weight`` is a dimensionless multiplier)."""
PLANT_KEYS = (*RANGE_KEYS, "grid_td_samples", "ensemble_scenario")
"""Every ``[tune]`` key whose default scales with the plant."""
WING_TS = MPCSettings().Ts
"""The wing's sample time, s (the unit the wing's Np and grid_td_samples are counted in)."""
WING_T = 0.5
"""The wing's time scale, s (:data:`cwstab.design.defaults.T_REF`)."""
GRID_TD_FRAC = 0.1
"""The least half-width of the tuning grid's delay, as a fraction of Td (the wing's 1 sample = 0.1 s of 1 s)."""
NP_MAX = 2000
"""``mpc.Np``'s upper bound."""


def tune_keys_given(config: Path | None) -> frozenset[str]:
    """The keys of ``config``'s ``[tune]`` table (none without a file): these keep their absolute meaning."""
    if config is None:
        return frozenset()
    doc = read_toml(Path(config), "config file", ConfigError)
    table = doc.get("tune", {})
    return frozenset(table) if isinstance(table, dict) else frozenset()


@dataclass(frozen=True)
class ScaledRange:
    """One ``[tune]`` default resolved for the plant: its key, value and the rule it came from."""

    key: str
    value: tuple[float, ...] | float | str
    rule: str


def _ratio(plant: float, wing: float) -> float:
    """``plant / wing`` (exactly 1.0 when equal, so the wing's ranges are reproduced bit for bit)."""
    return 1.0 if plant == wing else plant / wing


def _times(rng: tuple[float, ...], k: float) -> tuple[float, ...]:
    return tuple(v * k for v in rng)


def scaled_ranges(model: RollModel, settings: Settings) -> tuple[PlantScales, tuple[ScaledRange, ...]]:
    """Every key of :data:`PLANT_KEYS` resolved for ``model`` (τmax, σ and Ts from ``settings``), the wing's
    ranges (:class:`cwstab.config.TuneSettings` defaults) mapped by the plant's resolved defaults."""
    wing_t, wing_o, wing_m = TuneSettings(), ObserverSettings(), MPCSettings()
    Ts = settings.mpc.Ts
    p, defaults = resolve_defaults(model, settings.wing.tau_max_Nm, math.radians(settings.noise.imu_sigma_deg), Ts)
    d = {x.key: x.value for x in defaults}
    r_q = _ratio(d["mpc.q_theta"], wing_m.q_theta)
    r_r = _ratio(d["mpc.r_torque"], wing_m.r_torque)
    r_qt = _ratio(d["observer.Q"][2], wing_o.Q[2])
    r_R = _ratio(d["observer.R"], wing_o.R)
    r_wf = _ratio(d["observer.wind_filter_tau_s"], wing_o.wind_filter_tau_s)
    r_rt = _ratio(d["observer.rate_tau_s"], wing_o.rate_tau_s)
    s = _ratio(p.T, WING_T)
    r_qr = r_qt if s == 1.0 else r_qt / (s * s)
    logs = [
        math.log(abs(complex(z))) / math.log(abs(complex(w)))
        for z, w in zip(d["observer.poles"], wing_o.poles, strict=False)
    ]
    e = 1.0 if all(x == 1.0 for x in logs) else sum(logs) / len(logs)
    per = _ratio(p.T / Ts, WING_T / WING_TS)
    np_rng = tuple(float(min(max(round(v * per), 1), NP_MAX)) for v in wing_t.Np)
    td = model.delay
    td_samples = min(max(snap_near(GRID_TD_FRAC * td / Ts) if td > 0 else 0.0, 0.1), 20.0)
    why = f"T = {p.T:.4g} s, Ts = {Ts:.4g} s"
    out = (
        ScaledRange("Np", np_rng, f"the wing's [5, 60] × (T/Ts)/5 = ×{per:.4g} (horizon 1 … 12 T; {why})"),
        ScaledRange("q_theta", _times(wing_t.q_theta, r_q), f"[0.01, 10] × the default q_theta {d['mpc.q_theta']:.4g}"),
        ScaledRange(
            "r_torque", _times(wing_t.r_torque, r_r), f"[0.1, 30] × the default r_torque {d['mpc.r_torque']:.4g}"
        ),
        ScaledRange(
            "poles",
            tuple(z**e for z in wing_t.poles),
            f"the wing's [0.3, 0.95] at Ts = 0.1 s as continuous-time multiples: z^{e:.4g} ({why})",
        ),
        ScaledRange(
            "kalman_q_tau", _times(wing_t.kalman_q_tau, r_qt), f"[1e4, 1e10] × the default Q_τ / 3e8 = ×{r_qt:.4g}"
        ),
        ScaledRange("kalman_r", _times(wing_t.kalman_r, r_R), f"[1e-7, 1e-2] × the default R / 0.01 = ×{r_R:.4g}"),
        ScaledRange(
            "wind_filter_tau_s",
            _times(wing_t.wind_filter_tau_s, r_wf),
            f"[0, 1] s × the default wind filter / 0.3 s = ×{r_wf:.4g}",
        ),
        ScaledRange(
            "rate_tau_s", _times(wing_t.rate_tau_s, r_rt), f"[0.1, 10] s × the default rate τ / 2 s = ×{r_rt:.4g}"
        ),
        ScaledRange(
            "kalman_q_rate",
            _times(wing_t.kalman_q_rate, r_qr),
            f"[1e2, 1e8] × (Q_τ / 3e8)(0.5 s/T)² = ×{r_qr:.4g}",
        ),
        ScaledRange(
            "grid_td_samples",
            td_samples,
            f"10 % of Td = {td:.4g} s in samples of Ts = {Ts:.4g} s (within 0.1 … 20; 1 within ±12 % of 1)",
        ),
        ScaledRange(
            "ensemble_scenario",
            WING_STEP if is_paper_wing(model) else STEP,
            "the paper's wing: its 15 lb step"
            if is_paper_wing(model)
            else "the plant's reference step, 0.5 τmax (cwstab/simulate/plant_scenarios.py)",
        ),
    )
    return p, out


def plant_tune(model: RollModel, settings: Settings, given: Collection[str] = ()) -> Settings:
    """``settings`` with every ``[tune]`` key of :data:`PLANT_KEYS` not in ``given`` resolved for ``model``.

    ``settings`` are the design's (defaults already resolved: :func:`cwstab.steps.inputs.plant_settings`);
    ``given`` the keys the config file sets (:func:`tune_keys_given`), which keep their value.

    Raises
    ------
    ConfigError
        A key left out, and a plant without a time scale to resolve it by (K = B = 0 and no delay).
    """
    if all(k in given for k in PLANT_KEYS):
        return settings
    try:
        _, ranges = scaled_ranges(model, settings)
    except ConfigError as exc:
        raise ConfigError(
            f"tune: the [tune] ranges a config leaves out scale with the plant, and this one has none ({exc}); "
            f"set {', '.join(k for k in PLANT_KEYS if k not in given)} in [tune]"
        ) from None
    changes: dict[str, Any] = {r.key: r.value for r in ranges if r.key not in given}
    return dataclasses.replace(settings, tune=dataclasses.replace(settings.tune, **changes))


def space_lines(model: RollModel, settings: Settings, given: Collection[str] = ()) -> list[str]:
    """One Markdown bullet per ``[tune]`` key of :data:`PLANT_KEYS`: its value and where it came from."""
    _, ranges = scaled_ranges(model, settings)
    out = []
    for r in ranges:
        v = getattr(settings.tune, r.key)
        shown = "[" + ", ".join(f"{x:.4g}" for x in v) + "]" if isinstance(v, tuple) else f"{v}"
        src = "set in the config (absolute)" if r.key in given else r.rule
        out.append(f"- `{r.key}` = {shown}: {src}")
    return out + structure_lines(settings)


def structure_lines(settings: Settings) -> list[str]:
    """One bullet per tuned structure's own setting without a ``[tune]`` key (docs/tune.md, "per structure")."""
    from cwstab.registry import structure_params
    from cwstab.tune.space import PARAM_SPAN, param_range, tuned_structures

    own = {f.name for f in dataclasses.fields(TuneSettings)}
    declared = {p.name: p for p in structure_params()}
    out: list[str] = []
    for s in tuned_structures(settings.tune):
        for name in s.params:
            if name in own or any(f"`{name}`" in line for line in out):
                continue
            p, v = declared[name], settings.observer.param(name)
            low, high = param_range(p, settings.tune, settings.observer)
            out.append(
                f"- `{name}` = [{low:.4g}, {high:.4g}] {p.unit} ({s.name}): [v/{PARAM_SPAN:g}, v×{PARAM_SPAN:g}] of "
                f"the design's {name} v = {v:.4g} {p.unit}, clipped to [{p.low:g}, {p.high:g}]"
            )
    return out
