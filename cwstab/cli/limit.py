"""``cwstab limit``: the least settling time and peak any controller could reach (an oracle LP), and with
``--causal-chatter`` the least settling time of any linear controller that sees the wind through the noisy IMU
(an SOCP over the Youla parameter, :mod:`cwstab.limit.causal`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, load_cli_model
from cwstab.config import load_settings
from cwstab.errors import ExportError
from cwstab.limit import (
    DEFAULT_NOISE_MARGIN,
    causal_limit,
    causal_markdown,
    limit_markdown,
    scenario_limit,
    settle_text,
)
from cwstab.simulate.scenarios import select_scenarios
from cwstab.validate import check_scalar

DEFAULT_SCENARIOS = ("step_15lb", "step_25lb", "step_30lb")
"""Scenarios ``cwstab limit`` computes when none is named."""

ModelOpt = Annotated[
    Path | None, typer.Option("--model", help="model.toml with the plant's J, K, B, Td (default: nominal wing).")
]
ScenarioOpt = Annotated[
    list[str] | None,
    typer.Option("--scenario", help="Scenario (repeatable; default: step_15lb, step_25lb, step_30lb)."),
]
ReactionOpt = Annotated[
    list[float] | None,
    typer.Option("--reaction", help="Reaction time after each edge, s (repeatable; 0 = oracle; default: 0 and 0.1)."),
]
TauMaxOpt = Annotated[float | None, typer.Option("--tau-max", help="Torque limit τmax, N·m (default: [wing]).")]
CausalOpt = Annotated[
    float | None,
    typer.Option(
        "--causal-chatter",
        help="Also the causal limit: the least settle any linear controller seeing the noisy IMU reaches "
        "with at most this torque chatter (steady-state RMS from the noise), N·m.",
    ),
]
MarginOpt = Annotated[
    float,
    typer.Option(
        "--noise-margin",
        help="Causal limit: tighten the band by this many tip-noise RMS (0 = the mean response alone).",
    ),
]
OutOpt = Annotated[
    Path | None, typer.Option("--out", help="Write limit.csv, limit_trajectories.csv and limit.md here.")
]


def register(app: typer.Typer) -> None:
    """Register ``limit`` on ``app``."""

    @app.command("limit")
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

        if out is not None and out.exists() and not out.is_dir():
            raise ExportError(f"{out}: --out must be a directory")
        settings = load_settings(config)
        if tau_max is not None:
            tm = check_scalar("--tau-max", tau_max, low=0.0, low_open=True)
            settings = dataclasses.replace(settings, wing=dataclasses.replace(settings.wing, tau_max_Nm=tm))
        roll, _ = load_cli_model(model, delay)
        chosen = select_scenarios(settings, scenario or list(DEFAULT_SCENARIOS))
        reactions = [check_scalar("--reaction", r, low=0.0) for r in (reaction or [0.0, 0.1])]
        cap = (
            None if causal_chatter is None else check_scalar("--causal-chatter", causal_chatter, low=0.0, low_open=True)
        )
        margin = check_scalar("--noise-margin", noise_margin, low=0.0)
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
