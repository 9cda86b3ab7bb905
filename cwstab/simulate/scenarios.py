"""Disturbance scenarios as data: a named description of the wind torque τw(t), not code.

A scenario is a frozen :class:`Scenario` (name, duration, description, one disturbance).
A disturbance is one of a few *kinds*, each a small frozen dataclass that evaluates τw(t)
for an array of times (vectorised):

``weight_steps``
    Weights hung at the wingtip, piecewise constant: from ``times_s[i]`` on the weight is
    ``weights_lb[i]`` (lb, may be negative for the other wingtip); zero before the first time.
    τw = m·g·d/2.
``torque_steps``
    The same with the torque given directly in N·m (``torques_Nm``).
``wind_speed``
    A crosswind-speed profile through breakpoints (``times_s``, ``speeds_kmh``), held
    (``interpolation = "step"``, sudden changes) or linearly interpolated (``"linear"``), zero
    before the first time; τw = c·v·|v| with c from :class:`cwstab.config.WindSettings`.
``cosine_gust``
    A discrete "1 − cos" gust on top of a steady wind: v(t) = base + (peak − base)/2 ·
    (1 − cos(2π (t − start)/length)) for start ≤ t ≤ start + length, ``base_kmh`` otherwise; or, with
    ``peak_Nm`` (and ``base_Nm``) instead, the same bump on the torque itself (a plant with no wind model).
``turbulence``
    Dryden crosswind turbulence on a mean wind, seeded (:mod:`cwstab.simulate.turbulence`).

Users add or replace scenarios with ``[scenarios.NAME]`` tables in the config file (see
:func:`scenario_from_mapping` and ``docs/simulation.md``). The built-ins (the paper's wing, in lb) are in
:func:`builtin_scenarios` (the fault scenarios' tables in :mod:`cwstab.simulate.fault_scenarios`, re-exported
here); a model that is not the paper's wing gets the τmax-relative defaults of
:mod:`cwstab.simulate.plant_scenarios` instead (:func:`all_scenarios`, :func:`select_scenarios` with ``model``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.config import Settings
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.registry import SCENARIO_KINDS, names
from cwstab.simulate import turbulence
from cwstab.simulate.fault_scenarios import ANGLE_FAULT_TABLES as ANGLE_FAULT_TABLES
from cwstab.simulate.fault_scenarios import IMU_FAULT_TABLES as IMU_FAULT_TABLES
from cwstab.simulate.faults import SensorFaults, faults_from_mapping
from cwstab.simulate.plant_scenarios import is_paper_wing, plant_tables
from cwstab.units import KMH_MS, lb_torque
from cwstab.validate import FloatArray, check_array, check_choice, check_scalar

MAX_DURATION_S = 36000.0
"""Longest scenario accepted, s (10 h at 10 Hz is 360 000 samples per run)."""
VALUE_LIMITS = {"weights_lb": 1e6, "torques_Nm": 1e10, "speeds_kmh": 1000.0}
"""Largest magnitude accepted per breakpoint-value key (docs/ranges.md)."""


def _breakpoints(name: str, times: Any, values: Any, vname: str) -> tuple[FloatArray, FloatArray]:
    t = check_array(f"{name}.times_s", times, (None,))
    v = check_array(f"{name}.{vname}", values, (None,))
    lim = VALUE_LIMITS[vname]
    if np.any(np.abs(v) > lim):
        raise ConfigError(f"{name}.{vname}: expected values within ±{lim:g}, got {values!r}")
    if np.any(t > MAX_DURATION_S * 10):
        raise ConfigError(f"{name}.times_s: expected times <= {MAX_DURATION_S * 10:g} s, got {times!r}")
    if t.size == 0:
        raise ConfigError(f"{name}.times_s: expected at least one time")
    if v.size != t.size:
        raise ConfigError(f"{name}.{vname}: expected {t.size} values (one per time), got {v.size}")
    if np.any(t < 0) or np.any(np.diff(t) <= 0):
        raise ConfigError(f"{name}.times_s: expected non-negative, strictly increasing times")
    return t, v


def _held(t: FloatArray, times: FloatArray, values: FloatArray) -> FloatArray:
    """Piecewise-constant value from each breakpoint on, zero before the first."""
    idx = np.searchsorted(times, t, side="right") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)], 0.0)
    return np.asarray(out, dtype=float)


def _wind_torque(v_ms: FloatArray, settings: Settings) -> FloatArray:
    c = settings.wind.coefficient(settings.wing.arm_m)
    return np.asarray(c * v_ms * np.abs(v_ms), dtype=float)


@dataclass(frozen=True, eq=False)
class WeightSteps:
    """Wingtip weights, piecewise constant (lb from each time on; zero before the first)."""

    times_s: FloatArray
    weights_lb: FloatArray
    kind = "weight_steps"

    def torque(self, t: FloatArray, settings: Settings) -> FloatArray:
        """τw(t), N·m, for an array of times t (s)."""
        per_lb = lb_torque(1.0, settings.wing.arm_m)
        return _held(np.asarray(t, dtype=float), self.times_s, self.weights_lb * per_lb)

    def edges(self) -> FloatArray:
        """Times of the abrupt changes, s."""
        return self.times_s.copy()


@dataclass(frozen=True, eq=False)
class TorqueSteps:
    """Disturbance torque steps given in N·m (from each time on; zero before the first)."""

    times_s: FloatArray
    torques_Nm: FloatArray
    kind = "torque_steps"

    def torque(self, t: FloatArray, settings: Settings) -> FloatArray:
        """τw(t), N·m."""
        return _held(np.asarray(t, dtype=float), self.times_s, self.torques_Nm)

    def edges(self) -> FloatArray:
        """Times of the abrupt changes, s."""
        return self.times_s.copy()


@dataclass(frozen=True, eq=False)
class WindSpeed:
    """Crosswind-speed breakpoints (km/h), held or linearly interpolated; τw = c·v|v|."""

    times_s: FloatArray
    speeds_kmh: FloatArray
    interpolation: str = "step"
    kind = "wind_speed"

    def speed(self, t: FloatArray) -> FloatArray:
        """Wind speed v(t), m/s."""
        t = np.asarray(t, dtype=float)
        if self.interpolation == "step":
            v = _held(t, self.times_s, self.speeds_kmh)
        else:
            v = np.interp(t, self.times_s, self.speeds_kmh, left=0.0)
            v = np.where(t < self.times_s[0], 0.0, v)
        return np.asarray(v * KMH_MS, dtype=float)

    def torque(self, t: FloatArray, settings: Settings) -> FloatArray:
        """τw(t), N·m."""
        return _wind_torque(self.speed(t), settings)

    def edges(self) -> FloatArray:
        """Breakpoint times, s."""
        return self.times_s.copy()


def _cosine(t: FloatArray, start: float, length: float, peak: float, base: float) -> FloatArray:
    """base + (peak − base)/2 · (1 − cos(2π (t − start)/length)) inside the gust, ``base`` outside."""
    t = np.asarray(t, dtype=float)
    s = (t - start) / length
    inside = (s >= 0.0) & (s <= 1.0)
    bump = 0.5 * (1.0 - np.cos(2.0 * math.pi * np.clip(s, 0.0, 1.0)))
    return np.asarray(base + np.where(inside, (peak - base) * bump, 0.0), dtype=float)


@dataclass(frozen=True, eq=False)
class CosineGust:
    """Discrete 1 − cos gust from ``base_kmh`` to ``peak_kmh`` lasting ``length_s`` from ``start_s``.

    Given in N·m instead (``peak_Nm``, ``base_Nm``; a plant with no wind model), the bump is on the torque
    itself: τw = base + (peak − base)/2 · (1 − cos(…)).
    """

    start_s: float
    length_s: float
    peak_kmh: float
    base_kmh: float = 0.0
    peak_Nm: float | None = None
    base_Nm: float = 0.0
    kind = "cosine_gust"

    def speed(self, t: FloatArray) -> FloatArray:
        """Wind speed v(t), m/s (0 for a gust given in N·m)."""
        v = _cosine(t, self.start_s, self.length_s, self.peak_kmh, self.base_kmh)
        return np.asarray(v * KMH_MS, dtype=float)

    def torque(self, t: FloatArray, settings: Settings) -> FloatArray:
        """τw(t), N·m."""
        if self.peak_Nm is not None:
            return _cosine(t, self.start_s, self.length_s, self.peak_Nm, self.base_Nm)
        return _wind_torque(self.speed(t), settings)

    def edges(self) -> FloatArray:
        """The gust start, s (the settling time is measured from it)."""
        return np.array([self.start_s])


Disturbance = WeightSteps | TorqueSteps | WindSpeed | CosineGust | turbulence.Turbulence
KINDS = names(SCENARIO_KINDS)
"""The disturbance kinds a ``[scenarios.NAME]`` table may name."""


NO_FAULTS = SensorFaults()
"""A healthy sensor."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A named disturbance scenario.

    Parameters
    ----------
    name : str
        Identifier (the ``--scenario`` value and the row label in ``metrics.csv``).
    duration_s : float
        Simulated time, s (> 0).
    disturbance : Disturbance
        The wind-torque description.
    description : str
        One line for reports.
    sensor : SensorFaults
        Faults on the roll-measurement channel (:mod:`cwstab.simulate.faults`); none by default.
    """

    name: str
    duration_s: float
    disturbance: Disturbance
    description: str = ""
    sensor: SensorFaults = NO_FAULTS

    def tau_w(self, t: FloatArray, settings: Settings) -> FloatArray:
        """True wind torque τw(t), N·m, for an array of times t (s)."""
        return self.disturbance.torque(t, settings)

    def edges(self) -> FloatArray:
        """Disturbance-change times inside the run, s (used for per-edge settling)."""
        e = self.disturbance.edges()
        return e[(e >= 0.0) & (e < self.duration_s)]


_COMMON = {"kind", "duration_s", "description", "sensor"}
_KEYS: dict[str, set[str]] = {
    "weight_steps": {"times_s", "weights_lb"},
    "torque_steps": {"times_s", "torques_Nm"},
    "wind_speed": {"times_s", "speeds_kmh", "interpolation"},
    "cosine_gust": {"start_s", "length_s", "peak_kmh", "base_kmh", "peak_Nm", "base_Nm"},
    "turbulence": turbulence.KEYS,
}
_REQUIRED: dict[str, set[str]] = {
    "weight_steps": {"times_s", "weights_lb"},
    "torque_steps": {"times_s", "torques_Nm"},
    "wind_speed": {"times_s", "speeds_kmh"},
    "cosine_gust": {"start_s", "length_s"},
    "turbulence": turbulence.REQUIRED,
}


def scenario_from_mapping(name: str, table: Mapping[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from a ``[scenarios.NAME]`` table; errors name the scenario and key.

    Raises
    ------
    ConfigError
        Unknown kind or key, a missing key, or an invalid value.
    """
    p = f"scenarios.{name}"
    if not isinstance(table, Mapping):
        raise ConfigError(f"{p}: expected a table")
    kind = check_choice(f"{p}.kind", table.get("kind"), KINDS)
    allowed = _COMMON | _KEYS[kind]
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{p}.{key}: unknown key for kind {kind!r} (expected {', '.join(sorted(allowed))})")
    for key in sorted(_REQUIRED[kind] | {"duration_s"}):
        if key not in table:
            raise ConfigError(f"{p}.{key}: missing (required for kind {kind!r})")
    duration = check_scalar(f"{p}.duration_s", table["duration_s"], low=0.0, low_open=True, high=MAX_DURATION_S)
    desc = table.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"{p}.description: expected a string, got {desc!r}")
    dist: Disturbance
    if kind == "weight_steps":
        dist = WeightSteps(*_breakpoints(p, table["times_s"], table["weights_lb"], "weights_lb"))
    elif kind == "torque_steps":
        dist = TorqueSteps(*_breakpoints(p, table["times_s"], table["torques_Nm"], "torques_Nm"))
    elif kind == "wind_speed":
        t, v = _breakpoints(p, table["times_s"], table["speeds_kmh"], "speeds_kmh")
        interp = check_choice(f"{p}.interpolation", table.get("interpolation", "step"), ("step", "linear"))
        dist = WindSpeed(t, v, interp)
    elif kind == "turbulence":
        dist = turbulence.turbulence_from_table(p, table)
    else:
        dist = _cosine_gust(p, table)
    sensor = faults_from_mapping(f"{p}.sensor", table["sensor"]) if "sensor" in table else NO_FAULTS
    return Scenario(name=name, duration_s=duration, disturbance=dist, description=desc, sensor=sensor)


def _cosine_gust(p: str, table: Mapping[str, Any]) -> CosineGust:
    """A ``cosine_gust`` table: in km/h (``peak_kmh``, ``base_kmh``) or in N·m (``peak_Nm``, ``base_Nm``)."""
    kmh, nm = "peak_kmh" in table or "base_kmh" in table, "peak_Nm" in table or "base_Nm" in table
    if kmh and nm:
        raise ConfigError(f"{p}: give the gust in km/h (peak_kmh, base_kmh) or in N·m (peak_Nm, base_Nm), not both")
    peak_key = "peak_Nm" if nm else "peak_kmh"
    if peak_key not in table:
        raise ConfigError(f"{p}.{peak_key}: missing (required for kind 'cosine_gust')")
    lim = VALUE_LIMITS["torques_Nm"]
    start = check_scalar(f"{p}.start_s", table["start_s"], low=0.0, high=MAX_DURATION_S * 10)
    length = check_scalar(f"{p}.length_s", table["length_s"], low=1e-6, high=MAX_DURATION_S * 10)
    if nm:
        peak = check_scalar(f"{p}.peak_Nm", table["peak_Nm"], low=-lim, high=lim)
        base = check_scalar(f"{p}.base_Nm", table.get("base_Nm", 0.0), low=-lim, high=lim)
        return CosineGust(start_s=start, length_s=length, peak_kmh=0.0, peak_Nm=peak, base_Nm=base)
    return CosineGust(
        start_s=start,
        length_s=length,
        peak_kmh=check_scalar(f"{p}.peak_kmh", table["peak_kmh"], low=-1000.0, high=1000.0),
        base_kmh=check_scalar(f"{p}.base_kmh", table.get("base_kmh", 0.0), low=-1000.0, high=1000.0),
    )


BUILTIN_TABLES: dict[str, dict[str, Any]] = {
    "step_15lb": {
        "kind": "weight_steps",
        "duration_s": 60.0,
        "times_s": [10.0],
        "weights_lb": [15.0],
        "description": "15 lb at the wingtip from t = 10 s (≈ 8 km/h crosswind; the paper's Fig. 8)",
    },
    "square_gust_15lb": {
        "kind": "weight_steps",
        "duration_s": 115.0,
        "times_s": [15.0, 40.0, 65.0, 90.0],
        "weights_lb": [15.0, 0.0, 15.0, 0.0],
        "description": "15 lb on/off every 25 s from t = 15 s (the paper's Fig. 9)",
    },
    "wind_profile": {
        "kind": "wind_speed",
        "duration_s": 95.0,
        "times_s": [5.0, 25.0, 45.0, 60.0, 75.0],
        "speeds_kmh": [6.0, 10.0, 4.0, 8.0, 0.0],
        "interpolation": "step",
        "description": "crosswind 6 → 10 → 4 → 8 → 0 km/h with sudden changes (the paper's Fig. 3a kind)",
    },
    "cosine_gust": {
        "kind": "cosine_gust",
        "duration_s": 50.0,
        "start_s": 10.0,
        "length_s": 6.0,
        "peak_kmh": 10.0,
        "base_kmh": 0.0,
        "description": "discrete 1 − cos gust to 10 km/h over 6 s from t = 10 s",
    },
    "step_25lb": {
        "kind": "weight_steps",
        "duration_s": 60.0,
        "times_s": [10.0],
        "weights_lb": [25.0],
        "description": "25 lb at the wingtip from t = 10 s (≈ 612 N·m, near the ±800 N·m limit)",
    },
    "step_30lb": {
        "kind": "weight_steps",
        "duration_s": 60.0,
        "times_s": [10.0],
        "weights_lb": [30.0],
        "description": "30 lb at the wingtip from t = 10 s (≈ 734 N·m, 92 % of the limit: it binds for seconds)",
    },
    **ANGLE_FAULT_TABLES,
}
"""The built-in scenario descriptions (the same format as a ``[scenarios.NAME]`` table)."""


def builtin_scenarios() -> dict[str, Scenario]:
    """The built-in (wing) scenarios, by name, in report order."""
    return {name: scenario_from_mapping(name, table) for name, table in BUILTIN_TABLES.items()}


def default_tables(settings: Settings, model: RollModel | None = None) -> dict[str, dict[str, Any]]:
    """The default scenarios of ``model`` as tables: the wing's lb set on the paper's wing (or no model), else
    the τmax-relative set of :mod:`cwstab.simulate.plant_scenarios` (``settings.wing.tau_max_Nm``)."""
    if is_paper_wing(model):
        return dict(BUILTIN_TABLES)
    assert model is not None  # no model is the wing
    return plant_tables(model, settings.wing.tau_max_Nm)


def _known(settings: Settings, model: RollModel | None) -> tuple[dict[str, Scenario], list[str]]:
    """Every scenario known by name (the other set too) and the default names (the plant's set + config's)."""
    defaults = default_tables(settings, model)
    wing = is_paper_wing(model)
    other = plant_tables(model or RollModel.nominal(), settings.wing.tau_max_Nm) if wing else dict(BUILTIN_TABLES)
    tables = {
        **defaults,
        **{k: v for k, v in other.items() if k not in defaults},
        **IMU_FAULT_TABLES,
        **settings.scenarios,
    }
    known = {name: scenario_from_mapping(name, table) for name, table in tables.items()}
    return known, [*defaults, *(n for n in settings.scenarios if n not in defaults)]


def known_scenarios(settings: Settings, model: RollModel | None = None) -> dict[str, Scenario]:
    """Every scenario a name may select: ``model``'s defaults, the other set (wing lb / τmax-relative), the config's."""
    return _known(settings, model)[0]


def all_scenarios(settings: Settings, model: RollModel | None = None) -> dict[str, Scenario]:
    """The default scenarios of ``model`` updated with the config's ``[scenarios.NAME]`` tables (same name
    replaces), in report order; ``model=None`` is the paper's wing (its lb set)."""
    known, default = _known(settings, model)
    return {n: known[n] for n in default}


def select_scenarios(
    settings: Settings, names: list[str] | tuple[str, ...] | None = None, model: RollModel | None = None
) -> list[Scenario]:
    """The scenarios named (the plant's defaults when ``names`` is empty), or a ConfigError listing the known ones.

    Both default sets are known by name on any plant (``step_50pct`` on the wing, ``step_15lb`` on a rig).
    """
    known, default = _known(settings, model)
    if not names:
        return [known[n] for n in default]
    out = []
    for n in names:
        if n not in known:
            raise ConfigError(f"scenario {n!r}: unknown (known: {', '.join(known)})")
        out.append(known[n])
    return out


def check_faults(scenario: Scenario, settings: Settings) -> None:
    """Refuse a scenario whose sensor faults name an IMU or channel ``settings`` does not declare, before any run
    (what :func:`cwstab.simulate.closed_loop.simulate` and the batched engine check when they start).

    Raises
    ------
    ConfigError
        :meth:`cwstab.simulate.faults.SensorFaults.check`'s one line (``scenarios.NAME.sensor.KIND.imu: …``).
    """
    if not scenario.sensor:
        return
    from cwstab.config.sensors import resolved_imus
    from cwstab.sensors import control_imu

    imus = resolved_imus(settings.sensors, settings.mpc.Ts, settings.noise.imu_sigma_deg)
    scenario.sensor.check({m.index: m.channels for m in imus}, control_imu(imus).index)
