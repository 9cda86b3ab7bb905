"""``cwstab sweep``: Monte Carlo over the identified uncertainty, IMU noise and turbulence (batched, Dask)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt
from cwstab.cli.progress import StepBar
from cwstab.steps.sweep import SweepRequest, sweep_step
from cwstab.sweep.page import summary_lines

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
ConnectTimeoutOpt = Annotated[
    float | None,
    typer.Option("--connect-timeout", help="Seconds for each step of reaching the scheduler (default 5)."),
]
FallbackOpt = Annotated[
    str | None,
    typer.Option("--fallback", help="Scheduler lost mid-sweep: none (exit 2, keep the chunks done) or local."),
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
        connect_timeout: ConnectTimeoutOpt = None,
        fallback: FallbackOpt = None,
    ) -> None:
        """Run the controllers over an ensemble of plants, noise and turbulence; write the distribution."""
        req = SweepRequest(
            out, model, config, delay, samples, seed, source, scenario, controller, plant, imu_sigma_deg,
            chunk_size, workers, scheduler, connect_timeout, fallback,
        )  # fmt: skip
        with StepBar("sweep", eta=True) as bar:
            run = sweep_step(req, progress=bar.update, on_total=bar.start)
        for line in summary_lines(run.result):
            typer.echo(line)
        typer.echo(f"wrote {len(run.files)} files to {out}")
