"""What a sweep runs, checked before any work: scenarios, controllers, plant kind, the ensemble.

:func:`build_spec` validates everything (a bad distribution, an unknown scenario, a covariance that is not
positive semi-definite, a negative sample count...) and raises a :class:`~cwstab.errors.CwstabError` naming
the parameter before a single chunk runs, so a bad input never leaves anything half-written.
:func:`sweep` is the library step ``cwstab sweep`` calls: spec → run → table and summary.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cwstab.artifacts.model_toml import Covariance
from cwstab.config import Settings
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.simulate.batch import BATCH_NAMES
from cwstab.simulate.plant_scenarios import sweep_names
from cwstab.simulate.scenarios import Scenario, known_scenarios, scenario_from_mapping
from cwstab.simulate.turbulence import DEFAULT_TURBULENCE
from cwstab.sweep.ensemble import build_ensemble, read_covariance
from cwstab.sweep.run import ProgressFn, SweepRun, SweepSpec, run_sweep
from cwstab.sweep.scheduler import CONNECT_TIMEOUT_S

if TYPE_CHECKING:  # the tables only: `cwstab design`/`compare` build a spec without pandas (≈ 0.5 s of CPU)
    import pandas as pd


def sweep_scenarios(
    settings: Settings, names: tuple[str, ...] | list[str], model: RollModel | None = None
) -> tuple[Scenario, ...]:
    """The named scenarios (config, built-in, the plant's, or the sweep's default ``turbulence``).

    The default list (``[sweep] scenarios`` unchanged, the wing's) becomes the plant's own on a model that is
    not the paper's wing (:func:`cwstab.simulate.plant_scenarios.sweep_names`).
    """
    names = sweep_names(tuple(names), model)
    known = known_scenarios(settings, model)
    if "turbulence" not in known:
        known["turbulence"] = scenario_from_mapping("turbulence", DEFAULT_TURBULENCE)
    if not names:
        raise ConfigError("sweep.scenarios: expected at least one scenario")
    out = []
    for n in names:
        if n not in known:
            raise ConfigError(f"sweep.scenarios: {n!r} unknown (known: {', '.join(known)})")
        out.append(known[n])
    return tuple(out)


def build_spec(
    model: RollModel,
    settings: Settings,
    covariance: Covariance | None = None,
) -> SweepSpec:
    """Validate ``settings.sweep`` and draw the ensemble around ``model``."""
    sw = settings.sweep
    for c in sw.controllers:
        if c not in BATCH_NAMES:
            raise ConfigError(f"sweep.controllers: {c!r} unknown (expected one of {', '.join(BATCH_NAMES)})")
    if not sw.controllers:
        raise ConfigError("sweep.controllers: expected at least one controller")
    scenarios = sweep_scenarios(settings, sw.scenarios, model)
    model.delay  # noqa: B018 - a model without Td cannot be swept (raises ModelError naming it)
    ens = build_ensemble(model, sw, covariance)
    return SweepSpec(
        model=model,
        settings=settings,
        scenarios=scenarios,
        controllers=tuple(dict.fromkeys(sw.controllers)),
        ensemble=ens,
        plant=settings.sim.plant,
    )


@dataclass(frozen=True, eq=False)
class SweepResult:
    """A finished sweep: its table, summary, the run record and where the model came from."""

    table: pd.DataFrame
    summary: pd.DataFrame
    run: SweepRun
    model_path: Path | None
    covariance: Covariance | None


def sweep(
    model: RollModel,
    settings: Settings,
    model_path: Path | None = None,
    *,
    progress: ProgressFn | None = None,
    on_chunk: Any = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    fallback: str = "none",
) -> SweepResult:
    """Run the sweep ``settings.sweep`` describes on the design model (read from ``model_path`` if given).

    ``connect_timeout_s`` and ``fallback``: see :func:`cwstab.sweep.run.run_sweep`.
    """
    from cwstab.sweep.results import summary_frame, sweep_frame

    cov = read_covariance(model_path) if model_path is not None else None
    spec = build_spec(model, settings, cov)
    run = run_sweep(spec, progress=progress, on_chunk=on_chunk, connect_timeout_s=connect_timeout_s, fallback=fallback)
    model_arg = f" --model {model_path}" if model_path is not None else ""
    table = sweep_frame(run, model_arg)
    return SweepResult(table, summary_frame(table), run, model_path, cov)


def with_sweep(settings: Settings, **changes: Any) -> Settings:
    """``settings`` with ``[sweep]`` fields replaced (None values are ignored)."""
    ch = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(settings, sweep=dataclasses.replace(settings.sweep, **ch)) if ch else settings
