"""The sweep step: model.toml (+ its covariance) + settings + options → the ensemble's runs and their files."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cwstab.config import Settings, load_settings
from cwstab.errors import ConfigError
from cwstab.fileio import check_output_path
from cwstab.registry import PLANTS, names
from cwstab.steps.inputs import load_model
from cwstab.sweep.ensemble import read_covariance
from cwstab.sweep.outputs import write_sweep_outputs
from cwstab.sweep.run import ProgressFn
from cwstab.sweep.spec import SweepResult, build_spec, sweep, with_sweep
from cwstab.validate import check_choice, check_scalar


@dataclass(frozen=True)
class SweepRequest:
    """The options of ``cwstab sweep`` (None = the ``[sweep]`` / config value)."""

    out: Path
    model_path: Path | None = None
    config: Path | None = None
    delay: float | None = None
    samples: int | None = None
    seed: int | None = None
    source: str | None = None
    scenarios: Sequence[str] | None = None
    controllers: Sequence[str] | None = None
    plant: str | None = None
    imu_sigma_deg: float | None = None
    chunk_size: int | None = None
    workers: int | None = None
    scheduler: str | None = None


@dataclass(frozen=True, eq=False)
class SweepRun:
    """The finished sweep and the files written."""

    result: SweepResult
    files: tuple[Path, ...]


def request_settings(req: SweepRequest) -> Settings:
    """The settings of the request: the config with the options applied (validated)."""
    settings = load_settings(req.config)
    for name, v in (("--samples", req.samples), ("--chunk-size", req.chunk_size)):
        if v is not None and v < 1:
            raise ConfigError(f"{name}: expected >= 1, got {v}")
    settings = with_sweep(
        settings,
        samples=req.samples,
        seed=req.seed,
        source=req.source,
        scenarios=tuple(req.scenarios) if req.scenarios else None,
        controllers=tuple(req.controllers) if req.controllers else None,
        chunk_size=req.chunk_size,
        workers=req.workers,
        scheduler=req.scheduler,
    )
    if req.plant is not None:
        plant = check_choice("--plant", req.plant, names(PLANTS))
        settings = dataclasses.replace(settings, sim=dataclasses.replace(settings.sim, plant=plant))
    if req.imu_sigma_deg is not None:
        sigma = check_scalar("--imu-sigma-deg", req.imu_sigma_deg, low=0.0)
        settings = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=sigma))
    return settings


def sweep_step(
    req: SweepRequest, progress: ProgressFn | None = None, on_total: Callable[[int], None] | None = None
) -> SweepRun:
    """Validate everything (before any simulation), run the sweep, write its outputs into ``req.out``.

    ``on_total`` is called once with the closed-loop steps the sweep will run, after validation.
    """
    check_output_path("--out", req.out, [req.model_path, req.config], directory=True)
    settings = request_settings(req)
    model, _ = load_model(req.model_path, req.delay)
    cov = read_covariance(req.model_path) if req.model_path is not None else None
    spec = build_spec(model, settings, cov)  # distributions, covariance, scenarios, controllers
    if on_total is not None:
        on_total(spec.steps(spec.ensemble.n))
    result = sweep(model, settings, req.model_path, progress=progress)
    return SweepRun(result, tuple(write_sweep_outputs(result, req.out)))
