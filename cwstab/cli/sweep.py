"""``cwstab sweep``: Monte Carlo over the identified uncertainty, IMU noise and turbulence (batched, Dask)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from cwstab.cli.options import ConfigOpt, DelayOpt, load_cli_model
from cwstab.config import load_settings
from cwstab.errors import ConfigError, ExportError
from cwstab.validate import check_scalar

ModelOpt = Annotated[
    Path | None,
    typer.Option("--model", help="model.toml: the design model and its [covariance] or [stderr] (default: nominal)."),
]
OutOpt = Annotated[Path, typer.Option("--out", help="Write sweep.parquet, summary.csv, figures and sweep.md here.")]
SamplesOpt = Annotated[int | None, typer.Option("--samples", help="Number of sampled plants ([sweep] samples).")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Seed of the ensemble ([sweep] seed).")]
SourceOpt = Annotated[
    str | None, typer.Option("--source", help="Plant source: covariance (model.toml) or nominal ([sweep] source).")
]
ScenarioOpt = Annotated[
    list[str] | None, typer.Option("--scenario", help="Scenario (repeatable; 'turbulence' = Dryden default).")
]
ControllerOpt = Annotated[list[str] | None, typer.Option("--controller", help="Controller (repeatable).")]
PlantOpt = Annotated[str | None, typer.Option("--plant", help="Plant: simple (batched) or motors (per-sample loop).")]
SigmaOpt = Annotated[float | None, typer.Option("--imu-sigma-deg", help="IMU noise σ, degrees ([noise]).")]
ChunkOpt = Annotated[int | None, typer.Option("--chunk-size", help="Samples per task ([sweep] chunk_size).")]
WorkersOpt = Annotated[
    int | None, typer.Option("--workers", help="Local worker processes (0 = all CPUs, 1 = no Dask; [sweep] workers).")
]
SchedulerOpt = Annotated[
    str | None, typer.Option("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 ([sweep] scheduler).")
]


def register(app: typer.Typer) -> None:
    """Register ``sweep`` on ``app``."""

    @app.command("sweep")
    def sweep_cmd(
        out: OutOpt,
        model: ModelOpt = None,
        config: ConfigOpt = None,
        samples: SamplesOpt = None,
        seed: SeedOpt = None,
        source: SourceOpt = None,
        scenario: ScenarioOpt = None,
        controller: ControllerOpt = None,
        plant: PlantOpt = None,
        imu_sigma_deg: SigmaOpt = None,
        chunk_size: ChunkOpt = None,
        workers: WorkersOpt = None,
        scheduler: SchedulerOpt = None,
        delay: DelayOpt = None,
    ) -> None:
        """Run the controllers over an ensemble of plants, noise and turbulence; write the distribution."""
        from cwstab.artifacts.sweep import write_sweep_outputs
        from cwstab.sweep.spec import build_spec, sweep, with_sweep

        if out.exists() and not out.is_dir():
            raise ExportError(f"{out}: --out must be a directory")
        settings = load_settings(config)
        for name, v in (("--samples", samples), ("--chunk-size", chunk_size)):
            if v is not None and v < 1:
                raise ConfigError(f"{name}: expected >= 1, got {v}")
        settings = with_sweep(
            settings,
            samples=samples,
            seed=seed,
            source=source,
            scenarios=tuple(scenario) if scenario else None,
            controllers=tuple(controller) if controller else None,
            chunk_size=chunk_size,
            workers=workers,
            scheduler=scheduler,
        )
        if plant is not None:
            if plant not in ("simple", "motors"):
                raise ConfigError(f"--plant: expected 'simple' or 'motors', got {plant!r}")
            settings = dataclasses.replace(settings, sim=dataclasses.replace(settings.sim, plant=plant))
        if imu_sigma_deg is not None:
            check_scalar("--imu-sigma-deg", imu_sigma_deg, low=0.0)
            settings = dataclasses.replace(
                settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=imu_sigma_deg)
            )
        roll, _ = load_cli_model(model, delay)
        # validate everything (distributions, covariance, scenarios, controllers) before any work
        from cwstab.sweep.ensemble import read_covariance

        spec = build_spec(roll, settings, read_covariance(model) if model is not None else None)
        total = spec.steps(spec.ensemble.n)
        err = Console(stderr=True)
        with Progress(
            TextColumn("sweep {task.fields[steps]}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=err,
            transient=True,
        ) as bar:
            task = bar.add_task("sweep", total=total, steps=f"{total:,} steps")

            def on_progress(done: int, _total: int) -> None:
                bar.update(task, completed=done)

            result = sweep(roll, settings, model, progress=on_progress)
        paths = write_sweep_outputs(result, out)
        run = result.run
        typer.echo(
            f"{spec.ensemble.n} samples × {len(spec.scenarios)} scenarios × {len(spec.controllers)} controllers: "
            f"{run.steps:,} steps in {run.seconds:.1f} s ({run.steps / max(run.seconds, 1e-9):,.0f} steps/s, "
            f"{run.where})"
        )
        for r in result.summary.itertuples(index=False):
            typer.echo(
                f"  {r.scenario:<18} {r.controller:<18} settle p95 {r.settle_p95_s:.3g} s, "
                f"unstable {100 * r.unstable_frac:.2f} % [{100 * r.unstable_lo95:.2f}, {100 * r.unstable_hi95:.2f}], "
                f"not settled {100 * r.not_settled_frac:.1f} %"
            )
        typer.echo(f"wrote {len(paths)} files to {out}")
