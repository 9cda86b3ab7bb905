"""The :class:`Settings` of one cwstab run: one field per settings section, its plain-data form and its digest.

Re-exported by :mod:`cwstab.config`; reading it from TOML is :mod:`cwstab.config.loading`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from cwstab.config.control import MPCSettings, ObserverSettings, PIDSettings, SafetySettings
from cwstab.config.plant import MotorSettings, NoiseSettings, SimSettings, WindSettings, WingSettings
from cwstab.config.sensors import SensorSettings, resolved_imus
from cwstab.config.studies import CompareSettings, SweepSettings, TuneSettings


@dataclass(frozen=True)
class Settings:
    """All settings of one cwstab run (one field per section, ``scenarios`` and the list of ``scaled`` keys)."""

    wing: WingSettings = field(default_factory=WingSettings)
    noise: NoiseSettings = field(default_factory=NoiseSettings)
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    mpc: MPCSettings = field(default_factory=MPCSettings)
    pid: PIDSettings = field(default_factory=PIDSettings)
    wind: WindSettings = field(default_factory=WindSettings)
    sim: SimSettings = field(default_factory=SimSettings)
    motors: MotorSettings = field(default_factory=MotorSettings)
    safety: SafetySettings = field(default_factory=SafetySettings)
    sweep: SweepSettings = field(default_factory=SweepSettings)
    tune: TuneSettings = field(default_factory=TuneSettings)
    compare: CompareSettings = field(default_factory=CompareSettings)
    """What ``cwstab compare`` runs (``[compare] sensors``); not part of a design: left out of :meth:`to_dict`."""
    sensors: SensorSettings = field(default_factory=SensorSettings)
    """The IMUs (``[[sensors.imu]]``; none declared = the paper's single angle IMU, cwstab.config.sensors)."""
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Extra or replaced scenarios, ``name -> description table`` (see cwstab.simulate.scenarios)."""
    scaled: tuple[str, ...] = field(default=(), compare=False)
    """The settings (``"section.key"``) that were not set and scale with the plant: :func:`cwstab.config.load_settings`
    lists every key of :data:`cwstab.config.scale.SCALED_KEYS` its file leaves out, and
    :func:`cwstab.design.defaults.apply_defaults` replaces them for a model (docs/design.md). Empty (every value as
    given, the paper's wing for the defaults) when built in code. Not a section: left out of :meth:`to_dict`
    and :meth:`digest`."""

    def __post_init__(self) -> None:
        if not self.sensors.is_default:  # every IMU rate a multiple of the control rate (ConfigError naming it)
            resolved_imus(self.sensors, self.mpc.Ts, self.noise.imu_sigma_deg)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON/TOML-serialisable; complex poles as [re, im]).

        The structures' own settings (:attr:`ObserverSettings.params`) are keys of ``observer`` as in a config file.
        The default ``[sensors]`` (no IMU declared) and the keys of :data:`LATER_KEYS` at their defaults are left
        out, so that the settings of before they existed keep their digest (and their design.json still loads);
        ``[compare]`` is always left out.
        """
        out: dict[str, Any] = _jsonable(dataclasses.asdict(self))
        del out["scaled"]
        del out["compare"]  # what a comparison runs, not what is designed or simulated
        del out["observer"]["params"]  # the structures' own settings, written as the keys of [observer]
        out["observer"].update(dict(self.observer.params))
        for (section, key), default in LATER_KEYS.items():
            if out[section][key] == default:
                del out[section][key]
        if self.sensors.is_default:
            del out["sensors"]
        else:
            out["sensors"] = {"imu": [m.to_dict() for m in self.sensors.imu]}
        return out

    def digest(self) -> str:
        """Short SHA-256 of the settings' canonical JSON (identifies a design's settings).

        ``[sweep]`` is left out: it says how to sample plants, not what is designed or simulated.
        """
        body = {k: v for k, v in self.to_dict().items() if k != "sweep"}
        blob = json.dumps(body, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


LATER_KEYS: dict[tuple[str, str], Any] = {("observer", "sensors"): "angle", ("observer", "bias_tau_s"): 0.0}
"""Settings added after designs were first stored, with their defaults: :meth:`Settings.to_dict` leaves them out
when at the default (a test checks the defaults are the dataclasses')."""


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, complex):
        return obj.real if obj.imag == 0 else [obj.real, obj.imag]
    return obj
