"""``cwstab compare``: run the controllers on the scenarios, print the metrics, optionally write outputs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from cwstab.cli.options import ConfigOpt, DelayOpt, load_cli_model
from cwstab.compare import CompareResult, run_compare, total_sim_seconds, write_compare_outputs
from cwstab.config import load_settings
from cwstab.controllers.factory import CONTROLLER_NAMES
from cwstab.errors import ConfigError, ExportError
from cwstab.simulate.scenarios import select_scenarios

ModelOpt = Annotated[
    Path | None,
    typer.Option("--model", help="model.toml with the [model] J, K, B, Td (default: nominal wing)."),
]
ScenarioOpt = Annotated[
    list[str] | None, typer.Option("--scenario", help="Scenario to run (repeatable; default: all).")
]
ControllerOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--controller",
        help=f"Controller to run (repeatable; one of {', '.join(CONTROLLER_NAMES)}; default: all).",
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option("--out", help="Write metrics.csv, trajectories.csv, figures and compare.md here."),
]
PlantOpt = Annotated[str | None, typer.Option("--plant", help="Plant: simple (roll model) or motors (eq. 2–5).")]


def _cell(v: float | int | str) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "not settled"
        return "—" if math.isnan(v) else f"{v:.3g}"
    return str(v)


def metrics_table(result: CompareResult) -> Table:
    """The metrics as a rich table."""
    table = Table(title=f"cwstab compare (plant: {result.plant})", header_style="bold")
    heads = [
        "scenario",
        "controller",
        "settle s",
        "peak m",
        "IAE m·s",
        "RMS m",
        "max|τ| N·m",
        "sat",
        "QP fb",
        "ms med",
        "ms p99",
    ]
    for h in heads:
        table.add_column(h, justify="left" if h in ("scenario", "controller") else "right")
    for row in result.rows():
        table.add_row(
            str(row["scenario"]),
            str(row["controller"]),
            *(_cell(row[k]) for k in ("settling_time_s", "peak_tip_m", "iae_m_s", "rms_tip_m", "max_torque_Nm")),
            f"{100 * float(row['saturated_frac']):.0f}%",
            str(row["qp_fallbacks"]),
            f"{float(row['step_ms_median']):.3f}",
            f"{float(row['step_ms_p99']):.3f}",
        )
    return table


def register(app: typer.Typer) -> None:
    """Register ``compare`` on ``app``."""

    @app.command("compare")
    def compare_cmd(
        model: ModelOpt = None,
        config: ConfigOpt = None,
        scenario: ScenarioOpt = None,
        controller: ControllerOpt = None,
        out: OutOpt = None,
        plant: PlantOpt = None,
        delay: DelayOpt = None,
    ) -> None:
        """Run PID, unconstrained and constrained MPC on the scenarios and print the metrics."""
        if out is not None and out.exists() and not out.is_dir():
            raise ExportError(f"{out}: --out must be a directory")
        settings = load_settings(config)
        if plant is not None:
            if plant not in ("simple", "motors"):
                raise ConfigError(f"--plant: expected 'simple' or 'motors', got {plant!r}")
            settings = dataclasses.replace(settings, sim=dataclasses.replace(settings.sim, plant=plant))
        roll, _ = load_cli_model(model, delay)
        # validate names before any work
        chosen = select_scenarios(settings, scenario)
        names = list(controller) if controller else list(CONTROLLER_NAMES)
        for n in names:
            if n not in CONTROLLER_NAMES:
                raise ConfigError(f"--controller {n!r}: unknown (known: {', '.join(CONTROLLER_NAMES)})")
        total = total_sim_seconds(chosen, names, settings)
        err = Console(stderr=True)
        with Progress(
            TextColumn("{task.description:<34}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeElapsedColumn(),
            console=err,
            transient=True,
        ) as bar:
            task = bar.add_task("simulating", total=total)

            def on_progress(n: float, label: str) -> None:
                bar.update(task, advance=n, description=label)

            result = run_compare(roll, settings, [s.name for s in chosen], names, progress=on_progress)
        console = Console()
        if not console.is_terminal:  # piped or captured: do not squeeze the table into 80 columns
            console = Console(width=160)
        console.print(metrics_table(result))
        if out is not None:
            paths = write_compare_outputs(result, out)
            typer.echo(f"wrote {len(paths)} files to {out}")
