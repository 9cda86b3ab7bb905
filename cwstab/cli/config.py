"""``cwstab config --dump``: every setting with its unit, value and where it comes from (given, scaled or fixed).

The defaults that scale with the plant are shown as the design of ``--model`` (the nominal wing by default)
with ``--tau-max`` resolves them (:mod:`cwstab.design.defaults`, docs/design.md). Nothing is written.
"""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import ConfigOpt, DelayOpt, TauMaxOpt, examples, model_option

DumpOpt = Annotated[bool, typer.Option("--dump", help="Print every setting: name, value, unit and its source.")]
ModelOpt = Annotated[Path | None, model_option("to resolve the defaults that scale with the plant for")]

EPILOG = examples(
    "cwstab config --dump",
    "cwstab config --dump --model model.toml --tau-max 0.05",
    "cwstab config --dump --config rig.toml --model model.toml --delay 0.046",
)


def register(app: typer.Typer) -> None:
    """Register ``config`` on ``app``."""

    @app.command("config", epilog=EPILOG)
    def config_cmd(
        dump: DumpOpt = False,
        model: ModelOpt = None,
        config: ConfigOpt = None,
        tau_max: TauMaxOpt = None,
        delay: DelayOpt = None,
    ) -> None:
        """Show the settings a design would use: each with its unit, value and scale rule."""
        from cwstab.cli.options import load_cli_model, settings_with
        from cwstab.errors import ConfigError
        from cwstab.steps.config import dump_settings

        if not dump:
            raise ConfigError("config: nothing to do (give --dump)")
        settings = settings_with(config, tau_max)
        typer.echo(dump_settings(settings, load_cli_model(model, delay)[0], model, config), nl=False)
