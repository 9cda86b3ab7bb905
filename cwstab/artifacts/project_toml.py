"""``cwstab.toml``: a project file, the one reader. Logs, identify options, τmax, scenarios, sensor columns.

A project file says everything ``cwstab run`` (and ``make report PROJECT=...``) needs to go from a user's
own logs to a report: identify → design → compare (with the physical limit) → (sweep) → report. Paths
are relative to the project file's directory. Every table and key is checked here, before any work:
an unknown table or key, a wrong type, a log that does not exist, a log listed twice, an unknown
scenario, controller or column key, or conflicting identify options is one :class:`ConfigError` naming
the file and the key (``rig/cwstab.toml: logs.estimate[1]: step2.csv not found``).

::

    [project]
    name = "tabletop-rig"          # required; letters, digits, '-', '_', '.' (default output: reports/NAME)
    config = "rig_config.toml"     # optional cwstab settings file (design, simulation, [scenarios.NAME])
    tau_max_Nm = 0.05              # optional; overrides the config's [wing] tau_max_Nm
    out = "out"                    # optional output directory (relative to this file)

    [logs]
    estimate = ["steps.csv"]       # required: the logs to fit
    validate = ["validation.csv"]  # optional: held-out logs
    columns = { roll_deg = "encoder_deg", motor = "cmd_Nm" }   # optional: identify --columns
    resample = false               # optional: identify --resample

    [identify]                     # optional: identify's options (docs/identify.md)
    initial = "rest"               # method, initial, offset, delay, max_delay_s, lag, max_lag_s, coulomb,
                                   # stiffness, id_cutoff_hz, bootstrap, seed, lags, block_hz, allow_short,
                                   # covariance, unit_check

    [compare]                      # optional
    scenarios = []                 # default: the plant's (docs/simulation.md) and the config's
    controllers = []               # default: all
    plant = "simple"               # default: the config's [sim] plant
    limit = true                   # the physical limit and the ratios to it

    [report]                       # optional
    sweep_samples = 0              # Monte Carlo samples of the robustness section (0 = no sweep)
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cwstab.config import Settings, load_settings, with_tau_max
from cwstab.errors import ConfigError
from cwstab.fileio import read_toml
from cwstab.identify.result import IdentSettings
from cwstab.logs import CANONICAL
from cwstab.registry import PLANTS, names
from cwstab.simulate.plant_scenarios import PLANT_SET
from cwstab.simulate.scenarios import BUILTIN_TABLES
from cwstab.validate import check_int, check_scalar

PROJECT_FILE = "cwstab.toml"
"""The conventional name of a project file."""
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
"""A project name: a directory name on any system."""
MAX_SWEEP_SAMPLES = 100_000
"""Largest ``[report] sweep_samples``."""

_KEYS: dict[str, dict[str, str]] = {
    "project": {"name": "str", "config": "path", "tau_max_Nm": "float", "out": "str", "description": "str"},
    "logs": {"estimate": "paths", "validate": "paths", "columns": "table", "resample": "bool"},
    "identify": {
        "method": "str",
        "initial": "str",
        "offset": "str",
        "delay": "float",
        "max_delay_s": "float",
        "lag": "str",
        "max_lag_s": "float",
        "coulomb": "bool",
        "stiffness": "bool",
        "id_cutoff_hz": "float",
        "bootstrap": "int",
        "seed": "int",
        "lags": "int",
        "block_hz": "float",
        "allow_short": "bool",
        "covariance": "str",
        "unit_check": "bool",
    },
    "compare": {"scenarios": "strs", "controllers": "strs", "plant": "str", "limit": "bool"},
    "report": {"sweep_samples": "int"},
}
"""Every table and key of a project file, with its type."""
_REQUIRED = {("project", "name"), ("logs", "estimate")}


@dataclass(frozen=True)
class Project:
    """A parsed, validated project file (every path resolved against its directory).

    Attributes
    ----------
    path : Path
        The project file.
    name : str
        The project's name (the default output directory ``reports/NAME``).
    settings : Settings
        The config's settings with ``tau_max_Nm`` applied.
    config : Path or None
        The settings file.
    estimate, validate : tuple of Path
        Logs to fit and held-out logs.
    columns : dict
        Column mapping of identify (``--columns`` keys → header names).
    resample : bool
        Resample irregular timestamps (identify ``--resample``).
    ident : IdentSettings
        Identify's options.
    scenarios, controllers : tuple of str
        Subsets of compare (empty: the plant's defaults / all).
    plant : str or None
        Compare's plant instead of ``[sim] plant``.
    limit : bool
        Compute the physical limit in compare.
    sweep_samples : int
        Monte Carlo samples of the report's robustness section (0 = none).
    out : Path or None
        The output directory given in the file.
    description : str
        One line for the report.
    """

    path: Path
    name: str
    settings: Settings
    config: Path | None
    estimate: tuple[Path, ...]
    validate: tuple[Path, ...] = ()
    columns: dict[str, str] = field(default_factory=dict)
    resample: bool = False
    ident: IdentSettings = field(default_factory=IdentSettings)
    scenarios: tuple[str, ...] = ()
    controllers: tuple[str, ...] = ()
    plant: str | None = None
    limit: bool = True
    sweep_samples: int = 0
    out: Path | None = None
    description: str = ""

    def default_out(self) -> Path:
        """The output directory: ``[project] out`` (relative to the file), else ``reports/NAME`` (relative to cwd)."""
        return self.out if self.out is not None else Path("reports") / self.name


def _typed(key: str, value: Any, kind: str) -> Any:
    """``value`` checked against ``kind``; a ConfigError naming ``key``."""
    if kind in ("str", "path"):
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{key}: expected a non-empty string, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if kind == "int":
        return check_int(key, value)
    if kind == "float":
        return check_scalar(key, value)
    if kind in ("paths", "strs"):
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise ConfigError(f"{key}: expected a list of non-empty strings, got {value!r}")
        return tuple(value)
    if not isinstance(value, dict) or not all(isinstance(v, str) and v for v in value.values()):
        raise ConfigError(f'{key}: expected a table of strings (KEY = "column"), got {value!r}')
    return dict(value)


def _tables(doc: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Every table with its keys type-checked; unknown tables and keys and missing required ones refused."""
    out: dict[str, dict[str, Any]] = {}
    for sec, body in doc.items():
        if sec not in _KEYS:
            raise ConfigError(f"[{sec}]: unknown table (expected {', '.join(_KEYS)})")
        if not isinstance(body, dict):
            raise ConfigError(f"{sec}: expected a [{sec}] table")
        for key, value in body.items():
            if key not in _KEYS[sec]:
                raise ConfigError(f"{sec}.{key}: unknown key (expected one of {', '.join(sorted(_KEYS[sec]))})")
            out.setdefault(sec, {})[key] = _typed(f"{sec}.{key}", value, _KEYS[sec][key])
    for sec, key in sorted(_REQUIRED):
        if key not in out.get(sec, {}):
            raise ConfigError(f"{sec}.{key}: missing (required in a project file)")
    return out


def _logs(root: Path, key: str, paths: tuple[str, ...], seen: dict[Path, str]) -> tuple[Path, ...]:
    out = []
    for i, p in enumerate(paths):
        path = root / p
        if not path.is_file():
            raise ConfigError(f"{key}[{i}]: log {p} not found (looked for {path})")
        real = path.resolve()
        if real in seen:
            raise ConfigError(f"{key}[{i}]: log {p} is also {seen[real]}; a log is fitted or held out, not both")
        seen[real] = f"{key}[{i}]"
        out.append(path)
    return tuple(out)


def _check_names(t: dict[str, Any], settings: Settings) -> None:
    """Scenario, controller, plant and column names: each one known."""
    from cwstab.controllers.factory import check_controller_names

    known = {*BUILTIN_TABLES, *PLANT_SET, "turbulence", *settings.scenarios}
    for i, sc in enumerate(t.get("compare", {}).get("scenarios", ())):
        if sc not in known:
            raise ConfigError(f"compare.scenarios[{i}]: unknown scenario {sc!r} (known: {', '.join(sorted(known))})")
    if t.get("compare", {}).get("controllers"):
        check_controller_names(list(t["compare"]["controllers"]), "compare.controllers")
    plant = t.get("compare", {}).get("plant")
    if plant is not None and plant not in names(PLANTS):
        raise ConfigError(f"compare.plant: expected one of {', '.join(names(PLANTS))}, got {plant!r}")
    for key in t.get("logs", {}).get("columns", {}):
        if key not in CANONICAL:
            expected = ", ".join(sorted(CANONICAL))
            raise ConfigError(f"logs.columns.{key}: unknown column key (expected one of {expected})")


def _project(path: Path, doc: Mapping[str, Any]) -> Project:
    t = _tables(doc)
    root = path.parent
    pr = t["project"]
    if not NAME_RE.match(pr["name"]):
        raise ConfigError(
            f"project.name: expected letters, digits, '-', '_' or '.' (a directory name), got {pr['name']!r}"
        )
    config = root / pr["config"] if "config" in pr else None
    if config is not None and not config.is_file():
        raise ConfigError(f"project.config: settings file {pr['config']} not found (looked for {config})")
    tau_max = pr.get("tau_max_Nm")
    if tau_max is not None:
        check_scalar("project.tau_max_Nm", tau_max, low=0.0, low_open=True)
    settings = with_tau_max(load_settings(config), tau_max)
    seen: dict[Path, str] = {}
    lg = t["logs"]
    if not lg["estimate"]:
        raise ConfigError("logs.estimate: expected at least one log to fit")
    estimate = _logs(root, "logs.estimate", lg["estimate"], seen)
    validate = _logs(root, "logs.validate", lg.get("validate", ()), seen)
    _check_names(t, settings)
    opts = dict(t.get("identify", {}))
    try:
        ident = IdentSettings(**opts, arm_m=settings.wing.arm_m)
    except ConfigError as exc:
        raise ConfigError(f"identify: {exc}") from None
    cmp = t.get("compare", {})
    samples = t.get("report", {}).get("sweep_samples", 0)
    check_int("report.sweep_samples", samples, low=0, high=MAX_SWEEP_SAMPLES)
    return Project(
        path=path,
        name=pr["name"],
        settings=settings,
        config=config,
        estimate=estimate,
        validate=validate,
        columns=dict(lg.get("columns", {})),
        resample=lg.get("resample", False),
        ident=ident,
        scenarios=cmp.get("scenarios", ()),
        controllers=cmp.get("controllers", ()),
        plant=cmp.get("plant"),
        limit=cmp.get("limit", True),
        sweep_samples=samples,
        out=root / pr["out"] if "out" in pr else None,
        description=pr.get("description", ""),
    )


def read_project(path: Path | str) -> Project:
    """Read and validate a project file; a ConfigError ``FILE: key: what was expected`` otherwise."""
    path = Path(path)
    doc = read_toml(path, "project file", ConfigError)
    try:
        return _project(path, doc)
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


def with_out(project: Project, out: Path | None) -> Project:
    """``project`` with its output directory replaced (``--out``); None keeps it."""
    return project if out is None else dataclasses.replace(project, out=Path(out))
