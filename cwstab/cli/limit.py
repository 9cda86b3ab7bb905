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

EPILOG = examples(
    "cwstab limit",
    "cwstab limit --model model.toml --tau-max 600 --scenario step_30lb",
    "cwstab limit --reaction 0 --reaction 0.5 --out limit",
    "cwstab limit --causal-chatter 20 --scenario step_15lb",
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
        out: OutOpt = None,
    ) -> None:
        """Least settling time and least peak wingtip displacement of an oracle that waits out the delay."""
        from cwstab.artifacts.limit_csv import write_limit_dir
        from cwstab.cli.options import load_cli_model, settings_with
        from cwstab.fileio import check_output_path
        from cwstab.limit import causal_limit, causal_markdown, limit_markdown, scenario_limit, settle_text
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
        results = [scenario_limit(roll, settings, sc, r) for sc in chosen for r in reactions]
        typer.echo(f"{'scenario':<20} {'reaction s':>10} {'settle s':>9} {'peak m':>8}")
        for r in results:
            typer.echo(f"{r.scenario:<20} {r.reaction_s:>10g} {settle_text(r.settling_time_s):>9} {r.peak_tip_m:>8.4g}")
        causal = [causal_limit(roll, settings, sc, cap, noise_margin=margin) for sc in chosen] if cap else []
        if causal:
            typer.echo(f"causal limit (linear controllers, chatter <= {cap:g} N·m, noise margin {margin:g}):")
            typer.echo(f"{'scenario':<20} {'settle s':>9} {'chatter N·m':>12}")
            for c in causal:
                typer.echo(f"{c.scenario:<20} {settle_text(c.settling_time_s):>9} {c.chatter_Nm:>12.3g}")
        if out is not None:
            md = limit_markdown(results, roll, settings) + causal_markdown(causal)
            paths = write_limit_dir(results, md, out, causal)
            typer.echo(f"wrote {len(paths)} files to {out}")
