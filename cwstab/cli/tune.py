"""``cwstab tune``: optuna over the design settings; writes the Pareto front and the chosen design's config."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, examples, model_option

ModelOpt = Annotated[Path | None, model_option("to tune for (its [stderr] widens the robustness grid)")]
StorageOpt = Annotated[str, typer.Option("--storage", help="Optuna storage of the study, sqlite:///PATH.")]
StudyOpt = Annotated[str, typer.Option("--study", help="Study name inside the storage.")]
ResumeOpt = Annotated[bool, typer.Option("--resume", help="Continue the study already in the storage.")]
TrialsOpt = Annotated[int, typer.Option("--trials", help="Finished trials the study should hold in total.")]
TimeoutOpt = Annotated[
    float | None,
    typer.Option("--timeout", help="Wall-time budget per worker, s (default: none, run --trials).", show_default=False),
]
WorkersOpt = Annotated[int, typer.Option("--workers", help="Processes evaluating trials against the storage.")]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler address: run the workers as Dask tasks (default: local processes).",
        show_default=False,
    ),
]
OutOpt = Annotated[
    Path, typer.Option("--out", help="Directory for pareto.csv, trials.csv, pareto.png, chosen.toml, tune.md.")
]
CheckOpt = Annotated[
    int, typer.Option("--check-samples", help="Ensemble size of the final re-check of the chosen and default designs.")
]

EPILOG = examples(
    "cwstab tune --storage sqlite:///tune.db --out tune --trials 20",
    "cwstab tune --model model.toml --tau-max 600 --storage sqlite:///tune.db --out tune",
    "cwstab tune --storage sqlite:///tune.db --resume --trials 100 --workers 2 --out tune",
)


def register(app: typer.Typer) -> None:
    """Register ``tune`` on ``app``."""

    @app.command("tune", epilog=EPILOG)
    def tune_cmd(
        storage: StorageOpt,
        out: OutOpt,
        model: ModelOpt = None,
        config: ConfigOpt = None,
        delay: DelayOpt = None,
        study: StudyOpt = "cwstab-tune",
        resume: ResumeOpt = False,
        trials: TrialsOpt = 50,
        timeout: TimeoutOpt = None,
        workers: WorkersOpt = 1,
        scheduler: SchedulerOpt = None,
        check_samples: CheckOpt = 2000,
        tau_max: TauMaxOpt = None,
    ) -> None:
        """Search Np, weights, observer and wind filter for robust designs (optuna, multi-objective)."""
        from cwstab.cli.options import load_cli_model, settings_with
        from cwstab.fileio import check_output_path
        from cwstab.steps.inputs import plant_settings
        from cwstab.tune.evaluate import Evaluator, read_stderr
        from cwstab.tune.outputs import summarise, write_tune_dir
        from cwstab.tune.scale import plant_tune, space_lines, tune_keys_given
        from cwstab.tune.storage import sqlite_path
        from cwstab.tune.study import run_study
        from cwstab.validate import check_int

        # before any work or any storage is opened: never an input, never a loop (docs/safety.md)
        check_output_path("--out", out, [model, config, sqlite_path(storage)], directory=True)
        check_samples = check_int("--check-samples", check_samples, low=0, high=10_000_000)
        roll, source = load_cli_model(model, delay)
        settings, _ = plant_settings(settings_with(config, tau_max), roll, model, config)  # as cwstab design would
        given = tune_keys_given(config)
        settings = plant_tune(roll, settings, given)  # the [tune] ranges the config leaves out, in the plant's scale
        stderr = read_stderr(model)
        evaluator = Evaluator(roll, settings, stderr)  # validates the scenarios before anything is written
        records = run_study(
            storage,
            study,
            roll,
            settings,
            stderr=stderr,
            n_trials=trials,
            timeout_s=timeout,
            workers=workers,
            scheduler=scheduler,
            resume=resume,
        )
        summary = summarise(records, roll, settings, evaluator, check_samples=check_samples)
        header = [f"cwstab tune: model {source}; study {study!r} in {storage}; {len(records)} trials."]
        header += ["", "Search space (docs/tune.md, the space scales with the plant):"]
        header += space_lines(roll, settings, given)
        paths = write_tune_dir(summary, settings, out, header)
        c, d = summary.chosen, summary.default
        typer.echo(f"{len(records)} trials, {len(summary.front)} on the Pareto front")
        if d is not None:
            typer.echo(f"default: worst settle {d.values[0]:.3g} s, chatter {d.values[1]:.3g} N·m (trial {d.number})")
        typer.echo(f"chosen:  worst settle {c.values[0]:.3g} s, chatter {c.values[1]:.3g} N·m (trial {c.number})")
        typer.echo(f"wrote {len(paths)} files to {out}")
