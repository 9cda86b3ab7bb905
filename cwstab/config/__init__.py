"""Settings: frozen dataclasses with documented defaults, loadable from a TOML file.

Precedence is CLI option > config file > the defaults here. A config file has one table per
settings class (``[wing]``, ``[noise]``, ``[observer]``, ``[mpc]``, ``[pid]``, ``[wind]``, ``[sim]``,
``[motors]``, ``[safety]``, ``[sweep]``, ``[tune]``, ``[compare]``, ``[sensors]``) plus ``[scenarios.NAME]`` tables
that add or replace scenarios; an unknown table or key is an error that names it (a ``[model]`` table is skipped:
it is read by ``--plant-model``).

The sections live in :mod:`cwstab.config.plant` (wing, noise, wind, sim, motors),
:mod:`cwstab.config.control` (observer, mpc, pid, safety) and :mod:`cwstab.config.studies` (sweep, tune, compare),
:mod:`cwstab.config.sensors` (the IMUs);
:class:`Settings` in :mod:`cwstab.config.settings`, the TOML loading in :mod:`cwstab.config.loading`.
Import them from here.
"""

from __future__ import annotations

from cwstab.config.control import MPCSettings, ObserverSettings, PIDSettings, SafetySettings
from cwstab.config.loading import load_settings, section_from_mapping, settings_from_mapping, with_tau_max
from cwstab.config.plant import MotorSettings, NoiseSettings, SimSettings, WindSettings, WingSettings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.config.settings import Settings
from cwstab.config.studies import CompareSettings, SweepSettings, TuneSettings

__all__ = [
    "CompareSettings",
    "ImuSettings",
    "MPCSettings",
    "MotorSettings",
    "NoiseSettings",
    "ObserverSettings",
    "PIDSettings",
    "SafetySettings",
    "SensorSettings",
    "Settings",
    "SimSettings",
    "SweepSettings",
    "TuneSettings",
    "WindSettings",
    "WingSettings",
    "load_settings",
    "section_from_mapping",
    "settings_from_mapping",
    "with_tau_max",
]
