"""``cwstab sweep``: Monte Carlo over the identified uncertainty, IMU noise and turbulence (batched, Dask)."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, cfg_default, examples

ModelOpt = Annotated[
    Path | None,
    typer.Option(
        "--model",
        help="model.toml: the design model and its [covariance] or [stderr], the spread sampled "
        "(default: the nominal wing and a spread of σ = 10 % on J, K, B and 2/3 sample on Td, docs/sweep.md).",
        show_default=False,
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Write sweep.parquet, summary.csv, figures and sweep.md here (default: print the summary only).",
        show_default=False,
    ),
]
SamplesOpt = Annotated[
    int | None,
    typer.Option("--samples", help=f"Number of sampled plants ({cfg_default('sweep.samples')}).", show_default=False),
]
SeedOpt = Annotated[
    int | None, typer.Option("--seed", help=f"Seed of the ensemble ({cfg_default('sweep.seed')}).", show_default=False)
]
SourceOpt = Annotated[
    str | None,
    typer.Option(
        "--source",
        help=f"Plant source: covariance (of --model) or nominal (no spread) ({cfg_default('sweep.source')}).",
        show_default=False,
    ),
]
ScenarioOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--scenario",
        help=f"Scenario (repeatable; 'turbulence' = Dryden default; {cfg_default('sweep.scenarios')}).",
        show_default=False,
    ),
]
ControllerOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--controller",
        help=f"Controller (repeatable; {cfg_default('sweep.controllers')}).",
        show_default=False,
    ),
]
PlantOpt = Annotated[
    str | None,
    typer.Option(
        "--plant",
        help=f"Plant: simple (batched) or motors (per-sample loop) ({cfg_default('sim.plant')}).",
        show_default=False,
    ),
]
SigmaOpt = Annotated[
    float | None,
    typer.Option(
        "--imu-sigma-deg",
        help=f"IMU white noise σ on the roll angle, deg ({cfg_default('noise.imu_sigma_deg', 'deg')}).",
        show_default=False,
    ),
]
ChunkOpt = Annotated[
    int | None,
    typer.Option("--chunk-size", help=f"Samples per task ({cfg_default('sweep.chunk_size')}).", show_default=False),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        help=f"Local worker processes (0 = all CPUs, 1 = no Dask; {cfg_default('sweep.workers')}).",
        show_default=False,
    ),
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler address, e.g. tcp://host:8786 (default: a local cluster; the config's sweep.scheduler).",
        show_default=False,
    ),
]
ConnectTimeoutOpt = Annotated[
    float | None,
    typer.Option(
        "--connect-timeout", help="Time for each step of reaching the scheduler, s (default: 5 s).", show_default=False
    ),
]
FallbackOpt = Annotated[
    str | None,
    typer.Option(
        "--fallback",
        help="Scheduler lost mid-sweep: none (exit 2, keep the chunks done) or local (default: none).",
        show_default=False,
    ),
]

EPILOG = examples(
    "cwstab sweep --samples 200",
    "cwstab sweep --model model.toml --out sweep",
    "cwstab sweep --model model.toml --tau-max 600 --imu-sigma-deg 0.2 --workers 2 --out sweep",
    "cwstab sweep --source nominal --scenario turbulence --samples 500",
)


def register(app: typer.Typer) -> None:
    """Register ``sweep`` on ``app``."""

    @app.command("sweep", epilog=EPILOG)
    def sweep_cmd(
        out: OutOpt = None,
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
        tau_max: TauMaxOpt = None,
        connect_timeout: ConnectTimeoutOpt = None,
        fallback: FallbackOpt = None,
    ) -> None:
        """Run the controllers over an ensemble of plants, noise and turbulence; write the distribution."""
        from dataclasses import replace

        from cwstab.cli.progress import StepBar
        from cwstab.steps.sweep import SweepRequest, sweep_step
        from cwstab.sweep.page import summary_lines

        req = SweepRequest(
            out, model, config, delay, samples, seed, source, scenario, controller, plant, imu_sigma_deg,
            chunk_size, workers, scheduler, connect_timeout, fallback,
        )  # fmt: skip
        req = replace(req, tau_max=tau_max)
        with StepBar("sweep", eta=True) as bar:
            run = sweep_step(req, progress=bar.update, on_total=bar.start)
        lines = summary_lines(run.result)
        typer.echo(lines[0])
        typer.echo(f"plants: {run.result.run.spec.ensemble.source}")  # e.g. the nominal wing's default spread
        for line in lines[1:]:
            typer.echo(line)
        if out is None:
            typer.echo("nothing written (give --out DIR for sweep.parquet, summary.csv, figures and sweep.md)")
        else:
            typer.echo(f"wrote {len(run.files)} files to {out}")
