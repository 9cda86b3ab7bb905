"""Options and model loading shared by several commands (defined once, used everywhere)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cwstab.steps.inputs import load_model as load_cli_model

__all__ = ["ConfigOpt", "DelayOpt", "load_cli_model"]

ConfigOpt = Annotated[
    Path | None,
    typer.Option("--config", help="Settings TOML, one table per section (docs: README); unknown keys are errors."),
]
DelayOpt = Annotated[
    float | None, typer.Option("--delay", help="Input delay Td in s (overrides the model's; needed if it has none).")
]
