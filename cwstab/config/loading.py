"""Settings from TOML: each table coerced to its section's declared field types, unknown tables and keys named.

Precedence is CLI option > config file > the defaults of the section dataclasses. Re-exported by
:mod:`cwstab.config`.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

from cwstab.config.control import ObserverSettings
from cwstab.config.sensors import sensors_from_mapping
from cwstab.config.settings import Settings
from cwstab.errors import ConfigError
from cwstab.fileio import read_toml
from cwstab.registry import structure_params
from cwstab.validate import check_int, check_scalar

_SECTIONS = {f.name: f for f in fields(Settings) if f.name not in ("scenarios", "scaled")}
T = TypeVar("T")


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Convert a TOML value to the field's declared type, or raise ConfigError naming it."""
    origin = typing.get_origin(hint)
    if hint is float:
        return check_scalar(name, value)
    if hint is int:
        return check_int(name, value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        (inner, _ellipsis) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, inner) for i, v in enumerate(value))
    if hint is complex:
        if isinstance(value, list) and len(value) == 2:
            return complex(check_scalar(f"{name}.re", value[0]), check_scalar(f"{name}.im", value[1]))
        return complex(check_scalar(name, value))
    if isinstance(hint, types.UnionType):  # pragma: no cover - no such field yet
        raise ConfigError(f"{name}: unsupported type")
    raise ConfigError(f"{name}: unsupported setting type {hint!r}")  # pragma: no cover


def section_from_mapping(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    """Build settings dataclass ``cls`` from a mapping, rejecting unknown keys by name."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    # a section with declared extra keys (``[observer]``: the wind-torque structures' own settings) keeps them
    # in its ``params`` field as (name, value) pairs, in the file's order
    extra: set[str] = set()
    if cls is ObserverSettings:
        known.discard("params")
        extra = {p.name for p in structure_params()} - known
    for key in data:
        if key not in known | extra:
            raise ConfigError(f"{prefix}.{key}: unknown setting (expected one of {', '.join(sorted(known | extra))})")
    kwargs = {k: _coerce(f"{prefix}.{k}", v, hints[k]) for k, v in data.items() if k not in extra}
    if any(k in extra for k in data):
        kwargs["params"] = tuple((k, check_scalar(f"{prefix}.{k}", v)) for k, v in data.items() if k in extra)
    return cls(**kwargs)


def settings_from_mapping(doc: dict[str, Any], *, scaled: bool = False) -> Settings:
    """Build :class:`Settings` from a parsed TOML document.

    With ``scaled``, every key of :data:`cwstab.config.scale.SCALED_KEYS` the document does not set is listed
    in :attr:`Settings.scaled` (its default then scales with the plant: :func:`cwstab.design.defaults.apply_defaults`).
    """
    parts: dict[str, Any] = {}
    for key, value in doc.items():
        if key == "model":  # a rerun file of `cwstab sweep` is also a --plant-model file (read there)
            continue
        if key == "scenarios":
            if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
                raise ConfigError("scenarios: expected [scenarios.NAME] tables")
            parts["scenarios"] = dict(value)
            continue
        if key not in _SECTIONS:
            raise ConfigError(f"[{key}]: unknown section (expected {', '.join(sorted([*_SECTIONS, 'scenarios']))})")
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a [{key}] table")
        if key == "sensors":
            parts[key] = sensors_from_mapping(value)
            continue
        cls = typing.get_type_hints(Settings)[key]
        parts[key] = section_from_mapping(cls, value, key)
    if not scaled:
        return Settings(**parts)
    from cwstab.config.scale import SCALED_KEYS

    given = {f"{sec}.{k}" for sec, table in doc.items() if sec in _SECTIONS and isinstance(table, dict) for k in table}
    return Settings(**parts, scaled=tuple(k for k in SCALED_KEYS if k not in given))


def load_settings(path: Path | str | None) -> Settings:
    """Load settings from a TOML file (``None`` gives the defaults); errors name the file and key.

    The settings of :data:`cwstab.config.scale.SCALED_KEYS` the file does not set (all of them without a file)
    hold the paper's wing values and are listed in :attr:`Settings.scaled`: a step that has the model resolves
    them with :func:`cwstab.design.defaults.apply_defaults` (an old config loads as before; its values win).
    """
    if path is None:
        return settings_from_mapping({}, scaled=True)
    path = Path(path)
    doc = read_toml(path, "config file", ConfigError)
    try:
        return settings_from_mapping(doc, scaled=True)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def with_tau_max(settings: Settings, tau_max: float | None) -> Settings:
    """``settings`` with the motor torque limit ``[wing] tau_max_Nm`` replaced (a ``--tau-max`` option, N·m).

    ``None`` keeps the settings; a value must be finite and > 0 (ConfigError naming ``--tau-max``).
    """
    if tau_max is None:
        return settings
    tm = check_scalar("--tau-max", tau_max, low=0.0, low_open=True)
    return dataclasses.replace(settings, wing=dataclasses.replace(settings.wing, tau_max_Nm=tm))
