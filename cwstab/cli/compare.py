"""``cwstab compare``: run the controllers on the scenarios, print the metrics, optionally write outputs."""

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, cfg_default, examples, model_option
from cwstab.controllers.names import REGISTERED_NAMES
from cwstab.registry import PLANTS, help_list

if TYPE_CHECKING:
    from rich.table import Table

    from cwstab.compare.run import CompareResult
    from cwstab.compare.sensor_outputs import SensorComparison

CONTROLLERS_HELP = REGISTERED_NAMES
"""The names of :data:`cwstab.controllers.registry.CONTROLLER_NAMES`, from :mod:`cwstab.controllers.names` so that
``--help`` imports no controller (a test checks they match)."""

ModelOpt = Annotated[Path | None, model_option("with the design model's J, K, B, Td (from `cwstab identify`)")]
ScenarioOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--scenario",
        help="Scenario to run (repeatable; default: the model's defaults, the paper's lb set on the paper's wing "
        "and τmax-relative ones on any other plant: docs/simulation.md).",
        show_default=False,
    ),
]
ControllerOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--controller",
        help=f"Controller to run (repeatable; one of {', '.join(CONTROLLERS_HELP)}; default: all).",
        show_default=False,
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Write metrics.csv, trajectories.csv, figures and compare.md here (default: print only).",
        show_default=False,
    ),
]
PlantOpt = Annotated[
    str | None,
    typer.Option("--plant", help=f"Plant: {help_list(PLANTS)} ({cfg_default('sim.plant')}).", show_default=False),
]
PlantModelOpt = Annotated[
    Path | None,
    typer.Option(
        "--plant-model",
        help="model.toml whose [model] is the simulated plant (default: the design model).",
        show_default=False,
    ),
]
LimitOpt = Annotated[
    bool, typer.Option("--limit", help="Also compute the physical limit (cwstab limit) and each ratio to it.")
]
DesignOpt = Annotated[
    Path | None,
    typer.Option(
        "--design",
        help="Output directory of `cwstab design`: simulate exactly its design.json gains (default: design anew).",
        show_default=False,
    ),
]
WorkersOpt = Annotated[
    int | None,
    typer.Option(
        "--workers",
        help="Processes the runs are spread over, 1 to 64 (1: in this process; default: the CPUs, at most 4).",
        show_default=False,
    ),
]
CompiledOpt = Annotated[
    bool,
    typer.Option(
        "--c", help="With --design: run the MPCs as the design's exported C (compiled, loaded through ctypes)."
    ),
]
SensorsOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--sensors",
        help="Compare sensor sets side by side, comma-separated or repeated: angle (the paper's), angle@100Hz, "
        "angle+gyro, angle+gyro@100Hz, 2xangle+gyro@100Hz (two IMUs), SET:KEY=VALUE (keys angle_sigma °, "
        "gyro_sigma °/s, q, qv), config, FILE.toml, standard (the first four); writes sensor_metrics.csv with a "
        "sensor_set column and compare_sensors.png (docs/cli.md; default: one comparison, the config's sensors).",
        show_default=False,
    ),
]

EPILOG = examples(
    "cwstab compare",
    "cwstab compare --sensors angle,angle+gyro@100Hz --scenario step_15lb --controller mpc_constrained --out cmp",
    "cwstab compare --model model.toml --tau-max 600 --out cmp",
    "cwstab compare --design design --c --limit --out cmp",
)


def rich_table(result: "CompareResult") -> "Table":
    """The metrics table (:mod:`cwstab.compare.table`) as a rich table, in run order."""
    from rich.table import Table

    from cwstab.compare.table import metrics_table

    t = metrics_table(result.records(), sort=False, short=True, ratios=result.ratios())
    table = Table(title=f"cwstab compare (plant: {result.plant})", header_style="bold")
    for i, h in enumerate(t.headers):
        table.add_column(h, justify="left" if i < 2 else "right")
    for row in t.rows:
        table.add_row(*row)
    return table


def sensor_rich_table(comp: "SensorComparison") -> "Table":
    """The per-sensor-set metrics table (:func:`cwstab.compare.sensor_outputs.sensor_table`) as a rich table."""
    from rich.table import Table

    from cwstab.compare.sensor_outputs import sensor_table

    t = sensor_table(comp, short=True)
    table = Table(title=f"cwstab compare --sensors (plant: {comp.results[0].plant})", header_style="bold")
    for i, h in enumerate(t.headers):
        table.add_column(h, justify="left" if i < 3 else "right", no_wrap=i == 0)
    for row in t.rows:
        table.add_row(*row)
    return table


def register(app: typer.Typer) -> None:
    """Register ``compare`` on ``app``."""

    @app.command("compare", epilog=EPILOG)
    def compare_cmd(
        model: ModelOpt = None,
        config: ConfigOpt = None,
        scenario: ScenarioOpt = None,
        controller: ControllerOpt = None,
        out: OutOpt = None,
        plant: PlantOpt = None,
        delay: DelayOpt = None,
        design: DesignOpt = None,
        plant_model: PlantModelOpt = None,
        limit: LimitOpt = False,
        compiled: CompiledOpt = False,
        tau_max: TauMaxOpt = None,
        workers: WorkersOpt = None,
        sensors: SensorsOpt = None,
    ) -> None:
        """Run the controllers (PID, PID + wind feed-forward, both MPCs) on the scenarios and print the metrics."""
        from dataclasses import replace

        from rich.console import Console

        from cwstab.cli.progress import StepBar
        from cwstab.steps.compare import CompareRequest, compare_step  # matplotlib & co. only when running

        req = CompareRequest(model, config, delay, scenario, controller, plant, design, out)
        req = replace(req, plant_model=plant_model, limit=limit, compiled=compiled, tau_max=tau_max, workers=workers)
        req = replace(req, sensors=sensors)
        with StepBar("simulating") as bar:
            run = compare_step(req, progress=bar.advance, on_total=bar.start)
        console = Console() if Console().is_terminal else Console(width=160)  # piped: do not squeeze to 80
        console.print(rich_table(run.result) if run.sensors is None else sensor_rich_table(run.sensors))
        if out is not None:
            typer.echo(f"wrote {len(run.files)} files to {out}")
