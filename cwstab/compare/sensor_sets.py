"""Named sensor sets for ``cwstab compare --sensors`` (or ``[compare] sensors``): each a ``[sensors]`` + ``[observer]``
override of the settings.

A set is written as ``[2x]CHANNELS[@RATE[Hz]][:KEY=VALUE...]``, a ``.toml`` file, or ``config``:

* ``angle`` — the paper's sensor: one IMU, the roll angle at the control rate, read by the config's own observer
  (``[observer] sensors = "angle"``, no ``[sensors]`` IMU declared: today's simulation, bit for bit);
* ``angle@100Hz``, ``angle+gyro``, ``angle+gyro@100Hz``, ``2xangle+gyro@100Hz`` — one (two with ``2x``) IMU(s)
  with these channels at ``RATE`` (default: the control rate; a multiple of it), read by the IMU estimator
  (``[observer] sensors = "all"``, :mod:`cwstab.estimators.imu`);
* ``config`` — the settings as given (their own ``[sensors]`` and ``[observer]``);
* ``FILE.toml`` — a file of ``[[sensors.imu]]`` tables and an optional ``[observer]`` table (its keys replace the
  config's), e.g. a set with a bias, latency or quantisation.

Noise: the angle's σ is ``[noise] imu_sigma_deg`` (the identified one when the model has it,
:func:`cwstab.steps.inputs.plant_settings`); the gyro's is the PX4 logs' figure carried to the set's rate as white
noise (:func:`cwstab.limit.sensorsets.gyro_sigma`: 0.0099 °/s at 10 Hz, 0.0313 °/s per sample at 100 Hz).
Keys: ``angle_sigma`` (°), ``gyro_sigma`` (°/s per sample), ``q`` ((N·m)² per control period: the wind random
walk) and ``qv`` ((rad/s)²: the rate's process noise), e.g. ``angle+gyro@100Hz:gyro_sigma=0.05:q=10``.

The IMU estimator needs ``[observer] method = "kalman"``. A config that already has it keeps its Q and R (``q``,
``qv`` replace Q's entries); otherwise the set switches to the Kalman filter with R = σ_angle² (the true noise) and
Q = (0, qv, q) from :data:`GRID_STABLE` — the picks of ``bench/bench_sensors.py`` that kept every plant of the
issue's ±10 %/±1-sample tuning grid stable on the paper's wing (docs/control.md) — scaled to another plant as
variances of a torque and of a rate change per control period: q × (τmax/800 N·m)², qv × ((τmax/J)·Ts)² over the
wing's ((800 N·m/J_wing)·0.1 s)² (both factors 1 on the wing); the wind filter stays the config's.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cwstab.config import ImuSettings, ObserverSettings, SensorSettings, Settings
from cwstab.errors import ConfigError
from cwstab.estimators.registry import structure
from cwstab.model import RollModel

STANDARD = ("angle", "angle@100Hz", "angle+gyro", "angle+gyro@100Hz")
"""What ``--sensors standard`` expands to (the sets of ``bench/bench_sensors.py``)."""
CONFIG = "config"
"""The set that is the settings as given."""
KEYS = ("angle_sigma", "gyro_sigma", "q", "qv")
"""The ``:KEY=VALUE`` keys of a set."""
GRID_STABLE: dict[tuple[bool, bool], tuple[float, float]] = {
    (False, False): (300.0, 0.0),
    (False, True): (100.0, 0.0),
    (True, False): (300.0, 1e-6),
    (True, True): (1.0, 0.0),
}
"""(gyro, faster than the control rate) → (q (N·m)², qv (rad/s)²): the Kalman filter's process noise per control
period of a set, when the config has no Kalman filter of its own (``bench/bench_sensors.py``, docs/control.md)."""
WING_TAU_MAX, WING_TS = 800.0, 0.1
"""The paper's wing τmax (N·m) and control period (s), where :data:`GRID_STABLE` was measured."""
MAX_SETS = 8
"""Most sets one comparison runs."""
_SPEC = re.compile(r"^(?P<two>2x)?(?P<ch>angle(?:\+gyro)?)(?:@(?P<rate>[0-9.eE+-]+)(?:hz)?)?$", re.IGNORECASE)


@dataclass(frozen=True)
class SensorSet:
    """One sensor set of a comparison: its name and the settings it runs with.

    Attributes
    ----------
    name : str
        As written on the command line (a file: its path).
    settings : Settings
        The comparison's settings with this set's ``[sensors]`` and ``[observer]``.
    """

    name: str
    settings: Settings


def split_specs(specs: Sequence[str]) -> list[str]:
    """The set names of ``--sensors`` values (each comma-separated; ``standard`` expanded; repeats dropped)."""
    out: list[str] = []
    for spec in specs:
        for part in (p.strip() for p in spec.split(",")):
            if not part:
                continue
            for name in STANDARD if part == "standard" else (part,):
                if name not in out:
                    out.append(name)
    if not out:
        raise ConfigError("--sensors: expected sensor sets such as angle,angle+gyro@100Hz (docs/cli.md)")
    if len(out) > MAX_SETS:
        raise ConfigError(f"--sensors: expected at most {MAX_SETS} sensor sets, got {len(out)}")
    return out


def _number(spec: str, key: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(f"--sensors {spec!r}: {key}: expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0.0) and not (key == "qv" and v == 0.0):
        want = "a finite number ≥ 0" if key == "qv" else "a finite number > 0"
        raise ConfigError(f"--sensors {spec!r}: {key}: expected {want}, got {text!r}")
    return v


def _keys(spec: str, parts: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for p in parts:
        key, eq, val = p.partition("=")
        key = key.strip()
        if not eq or key not in KEYS:
            raise ConfigError(f"--sensors {spec!r}: {p!r}: expected KEY=VALUE with KEY one of {', '.join(KEYS)}")
        if key in out:
            raise ConfigError(f"--sensors {spec!r}: {key} given twice")
        out[key] = _number(spec, key, val.strip())
    return out


def _observer(
    spec: str,
    settings: Settings,
    sigma_deg: float,
    gyro: bool,
    fast: bool,
    keys: dict[str, float],
    model: RollModel | None = None,
) -> ObserverSettings:
    """The ``[observer]`` of an IMU-estimator set (see the module docstring)."""
    obs = settings.observer
    if obs.method == "kalman":
        q = list(obs.Q)
        if "qv" in keys:
            q[1] = keys["qv"]
        if "q" in keys:
            q[2] = keys["q"]
        return dataclasses.replace(obs, sensors="all", Q=tuple(q))
    if structure(obs.disturbance).n_states != 3:  # the grid-stable Q below is (θ, θ', τw)
        raise ConfigError(
            f"--sensors {spec!r}: the IMU estimator of a {obs.disturbance!r} wind model needs the config's own "
            '[observer] method = "kalman" with its Q (one per state)'
        )
    q0, qv0 = GRID_STABLE[(gyro, fast)]
    wing, tau = RollModel.nominal(), settings.wing.tau_max_Nm
    J = wing.J if model is None else model.J
    q_scale = (tau / WING_TAU_MAX) ** 2
    qv_scale = ((tau / J) * settings.mpc.Ts / ((WING_TAU_MAX / wing.J) * WING_TS)) ** 2
    Q = (0.0, keys.get("qv", qv0 * qv_scale), keys.get("q", q0 * q_scale))
    return dataclasses.replace(obs, method="kalman", sensors="all", R=math.radians(sigma_deg) ** 2, Q=Q)


def _named(spec: str, settings: Settings, model: RollModel | None = None) -> Settings:
    head, *rest = spec.split(":")
    m = _SPEC.match(head.strip())
    if m is None:
        raise ConfigError(
            f"--sensors {spec!r}: expected [2x]angle[+gyro][@RATEHz][:KEY=VALUE...], config, standard or a .toml "
            "file (e.g. angle, angle+gyro@100Hz; docs/cli.md)"
        )
    keys = _keys(spec, rest)
    Ts = settings.mpc.Ts
    gyro, two = "gyro" in m["ch"].lower(), m["two"] is not None
    rate = None if m["rate"] is None else _number(spec, "rate", m["rate"])
    if not gyro and not two and rate is None:  # the paper's: the config's observer on the angle
        if "q" in keys or "qv" in keys or "gyro_sigma" in keys:
            bad = next(k for k in ("q", "qv", "gyro_sigma") if k in keys)
            raise ConfigError(
                f"--sensors {spec!r}: {bad}: only for a set read by the IMU estimator (a gyro, an @rate or 2x)"
            )
        imus = () if "angle_sigma" not in keys else (ImuSettings(angle_sigma_deg=keys["angle_sigma"]),)
        obs = dataclasses.replace(settings.observer, sensors="angle")
        return dataclasses.replace(settings, sensors=SensorSettings(imu=imus), observer=obs)
    from cwstab.limit.sensorsets import gyro_sigma

    hz = 1.0 / Ts if rate is None else rate
    ratio = max(1, round(hz * Ts))
    channels = ("angle", "rate") if gyro else ("angle",)
    rate_sigma = keys.get("gyro_sigma", math.degrees(gyro_sigma(None, ratio, Ts)))
    if "gyro_sigma" in keys and not gyro:
        raise ConfigError(f"--sensors {spec!r}: gyro_sigma: the set has no gyro (write angle+gyro)")
    imu = ImuSettings(
        channels=channels, rate_hz=rate, angle_sigma_deg=keys.get("angle_sigma"), rate_sigma_deg_s=rate_sigma
    )
    sigma = keys.get("angle_sigma", settings.noise.imu_sigma_deg)
    obs = _observer(spec, settings, sigma, gyro, ratio > 1, keys, model)
    return dataclasses.replace(settings, sensors=SensorSettings(imu=(imu, imu) if two else (imu,)), observer=obs)


def _from_file(spec: str, settings: Settings) -> Settings:
    from cwstab.config.loading import section_from_mapping
    from cwstab.config.sensors import sensors_from_mapping
    from cwstab.fileio import read_toml

    path = Path(spec)
    doc = read_toml(path, "sensor set file", ConfigError)
    for key in doc:
        if key not in ("sensors", "observer"):
            raise ConfigError(
                f"{path}: [{key}]: unknown section (a sensor set file holds [[sensors.imu]] and [observer])"
            )
    if "sensors" not in doc:
        raise ConfigError(f"{path}: expected [[sensors.imu]] tables")
    try:
        sensors = sensors_from_mapping(doc["sensors"])
        table = doc.get("observer", {})
        if not isinstance(table, dict):
            raise ConfigError("observer: expected an [observer] table")
        given = section_from_mapping(ObserverSettings, table, "observer")
        obs = dataclasses.replace(settings.observer, **{k: getattr(given, k) for k in table})
        return dataclasses.replace(settings, sensors=sensors, observer=obs)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def sensor_set(spec: str, settings: Settings, model: RollModel | None = None) -> SensorSet:
    """The set ``spec`` (see the module docstring) applied to ``settings`` (for the design ``model``, default the
    paper's wing: the scale of the Kalman filter's Q), validated.

    Raises
    ------
    ConfigError
        An unknown set or key, a rate that is not a multiple of the control rate, σ ≤ 0, a missing or malformed
        file: one line naming the set.
    """
    if spec == CONFIG:
        return SensorSet(spec, settings)
    try:
        # Settings' own checks run on the replaced settings (every IMU rate a multiple of the control rate)
        out = _from_file(spec, settings) if spec.lower().endswith(".toml") else _named(spec, settings, model)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(("--sensors", spec)) else f"--sensors {spec!r}: {msg}") from None
    return SensorSet(spec, out)


def sensor_sets(
    specs: Sequence[str], settings: Settings, model: RollModel | None = None, where: str = "--sensors"
) -> tuple[SensorSet, ...]:
    """Every set of the ``--sensors`` values (:func:`split_specs`), each validated before any is run.

    ``where`` names the values in an error instead of ``--sensors`` (the config key: ``FILE: compare.sensors``).
    """
    try:
        return tuple(sensor_set(s, settings, model) for s in split_specs(specs))
    except ConfigError as exc:
        if where == "--sensors":
            raise
        msg = str(exc)
        tail = msg[len("--sensors") :] if msg.startswith("--sensors") else f": {msg}"
        raise ConfigError(f"{where}{tail}") from None
