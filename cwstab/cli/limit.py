"""``cwstab limit``: the least settling time and peak any controller could reach (an oracle LP), and with
``--causal-chatter`` the least settling time of any linear controller that sees the wind through the noisy IMU
(an SOCP over the Youla parameter, :mod:`cwstab.limit.causal`)."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, examples, model_option

DEFAULT_SCENARIOS = ("step_15lb", "step_25lb", "step_30lb")
"""Scenarios ``cwstab limit`` computes when none is named, on the paper's wing (on another plant:
``cwstab.simulate.plant_scenarios.LIMIT_SET``, a test checks the wing's against ``WING_LIMIT_SET``)."""
DEFAULT_NOISE_MARGIN = 3.0
"""The ``--noise-margin`` default: :data:`cwstab.limit.causal.DEFAULT_NOISE_MARGIN` (a test checks they match)."""
DEFAULT_FAST_TAPS = 20
"""The ``--fast-taps`` default: :data:`cwstab.limit.causal.DEFAULT_FAST_TAPS` (a test checks they match)."""

ModelOpt = Annotated[Path | None, model_option("with the plant's J, K, B, Td")]
ScenarioOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--scenario",
        help=f"Scenario (repeatable; default: {', '.join(DEFAULT_SCENARIOS)} on the paper's wing, "
        "step_50pct and step_90pct on any other plant).",
        show_default=False,
    ),
]
ReactionOpt = Annotated[
    list[float] | None,
    typer.Option(
        "--reaction",
        help="Reaction time after each edge, s (repeatable; 0 = oracle; default: 0 and 0.1 s).",
        show_default=False,
    ),
]
CausalOpt = Annotated[
    float | None,
    typer.Option(
        "--causal-chatter",
        help="Also the causal limit: the least settle any linear controller seeing the noisy IMU reaches "
        "with at most this torque chatter (steady-state RMS from the noise), N·m (default: not computed).",
        show_default=False,
    ),
]
MarginOpt = Annotated[
    float,
    typer.Option(
        "--noise-margin",
        help="Causal limit: tighten the band by this many tip-noise RMS, dimensionless (0 = the mean response alone).",
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Write limit.csv, limit_trajectories.csv and limit.md here (default: print only).",
        show_default=False,
    ),
]

SetsOpt = Annotated[
    bool,
    typer.Option(
        "--sensor-sets",
        help="With --causal-chatter: the causal limit of each scenario through each named sensor set (angle / angle "
        "+ rate, at the control / the IMU rate, two IMUs when configured or --two-imus) and the configured one, one "
        "table at the same chatter cap (docs/limit.md).",
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--sensor-set",
        help="With --causal-chatter: also this set of configured channels, comma-separated, e.g. "
        "imu0.angle,imu0.rate (repeatable; default: none).",
        show_default=False,
    ),
]
ImuRateOpt = Annotated[
    float | None,
    typer.Option(
        "--imu-rate",
        help="IMU rate of the named '@ IMU rate' sets, Hz, a multiple of the control rate (default: IMU 0's "
        "when faster than the control rate, else 100 Hz).",
        show_default=False,
    ),
]
TwoImusOpt = Annotated[
    bool, typer.Option("--two-imus", help="Add the named set 'two IMUs angle + rate' with one IMU configured.")
]
TapsOpt = Annotated[int, typer.Option("--taps", help="Causal limit: taps of each lifted FIR, one per Ts (>= 10).")]
FastTapsOpt = Annotated[
    int,
    typer.Option(
        "--fast-taps",
        help="Causal limit per sensor set: taps of every lifted FIR but the control-rate angle's (an angle's "
        "intersample phases, every gyro phase).",
    ),
]

EPILOG = examples(
    "cwstab limit",
    "cwstab limit --model model.toml --tau-max 600 --scenario step_30lb",
    "cwstab limit --reaction 0 --reaction 0.5 --out limit",
    "cwstab limit --causal-chatter 34 --sensor-sets --scenario step_15lb --scenario cosine_gust --out limit",
)


def register(app: typer.Typer) -> None:
    """Register ``limit`` on ``app``."""

    @app.command("limit", epilog=EPILOG)
    def limit_cmd(
        model: ModelOpt = None,
        config: ConfigOpt = None,
        delay: DelayOpt = None,
        scenario: ScenarioOpt = None,
        reaction: ReactionOpt = None,
        tau_max: TauMaxOpt = None,
        causal_chatter: CausalOpt = None,
        noise_margin: MarginOpt = DEFAULT_NOISE_MARGIN,
        sensor_sets: SetsOpt = False,
        sensor_set: SetOpt = None,
        imu_rate: ImuRateOpt = None,
        two_imus: TwoImusOpt = False,
        taps: TapsOpt = 200,
        fast_taps: FastTapsOpt = DEFAULT_FAST_TAPS,
        out: OutOpt = None,
    ) -> None:
        """Least settling time and least peak wingtip displacement of an oracle that waits out the delay."""
        from cwstab.artifacts.limit_csv import write_limit_dir
        from cwstab.cli.limit_sensors import chosen_sets, reproduce_command
        from cwstab.cli.options import load_cli_model, settings_with
        from cwstab.errors import ConfigError
        from cwstab.fileio import check_output_path
        from cwstab.limit import causal_limit, causal_markdown, limit_markdown, scenario_limit, settle_text
        from cwstab.limit.sensorsets import sensor_markdown, sensor_set_limits, sensor_table_text
        from cwstab.simulate.plant_scenarios import LIMIT_SET, default_set
        from cwstab.simulate.scenarios import select_scenarios
        from cwstab.steps.inputs import plant_settings
        from cwstab.validate import check_scalar

        if out is not None:  # before any work: never an input, never a loop (docs/safety.md)
            check_output_path("--out", out, [model, config], directory=True)
        roll, _ = load_cli_model(model, delay)
        settings, _ = plant_settings(settings_with(config, tau_max), roll, model, config)  # as cwstab design would
        default = default_set(roll, DEFAULT_SCENARIOS, LIMIT_SET)
        chosen = select_scenarios(settings, scenario or list(default), model=roll)
        reactions = [check_scalar("--reaction", r, low=0.0) for r in (reaction or [0.0, 0.1])]
        from cwstab.limit.causal import MAX_NOISE_MARGIN

        tmax = settings.wing.tau_max_Nm  # an RMS torque above τmax caps nothing: the motors clip there
        cap = (
            None
            if causal_chatter is None
            else check_scalar("--causal-chatter", causal_chatter, low=0.0, low_open=True, high=tmax)
        )
        margin = check_scalar("--noise-margin", noise_margin, low=0.0, high=MAX_NOISE_MARGIN)
        n_taps = int(check_scalar("--taps", taps, low=10, high=2000))
        n_fast = int(check_scalar("--fast-taps", fast_taps, low=1, high=2000))
        wanted = sensor_sets or bool(sensor_set) or imu_rate is not None or two_imus
        if wanted and cap is None:
            raise ConfigError("--sensor-sets, --sensor-set, --imu-rate, --two-imus: expected --causal-chatter too")
        sets = chosen_sets(settings, sensor_sets, sensor_set or [], imu_rate, two_imus) if wanted else ()
        results = [scenario_limit(roll, settings, sc, r) for sc in chosen for r in reactions]
        typer.echo(f"{'scenario':<20} {'reaction s':>10} {'settle s':>9} {'peak m':>8}")
        for r in results:
            typer.echo(f"{r.scenario:<20} {r.reaction_s:>10g} {settle_text(r.settling_time_s):>9} {r.peak_tip_m:>8.4g}")
        causal = [causal_limit(roll, settings, sc, cap, n_taps=n_taps, noise_margin=margin) for sc in chosen if cap]
        if causal:
            typer.echo(f"causal limit (linear controllers, chatter <= {cap:g} N·m, noise margin {margin:g}):")
            typer.echo(f"{'scenario':<20} {'settle s':>9} {'chatter N·m':>12}")
            for c in causal:
                typer.echo(f"{c.scenario:<20} {settle_text(c.settling_time_s):>9} {c.chatter_Nm:>12.3g}")
        section, table = "", None
        if sets and cap is not None:
            table = sensor_set_limits(
                roll,
                settings,
                chosen,
                sets,
                cap,
                n_taps=n_taps,
                n_fast=n_fast,
                noise_margin=margin,
                base_results=causal,
                progress=lambda c: typer.echo(f"  {c.scenario} / {c.sensor_set}: {settle_text(c.settling_time_s)} s"),
            )
            typer.echo(f"causal limit per sensor set (least settle s, chatter <= {cap:g} N·m):")
            for line in sensor_table_text(table):
                typer.echo(line)
            opts = (sensor_sets, sensor_set, imu_rate, two_imus, n_taps, n_fast)
            command = reproduce_command(model, config, delay, tau_max, chosen, reaction, cap, margin, *opts, out)
            section = sensor_markdown(table, settings, command)
        if out is not None:
            md = limit_markdown(results, roll, settings) + causal_markdown(causal) + section
            paths = write_limit_dir(results, md, out, causal, table)
            typer.echo(f"wrote {len(paths)} files to {out}")
