"""`cwstab compare` (placeholder: replaced by the module that implements it)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Register the command on ``app``."""

    @app.command("compare")
    def _cmd() -> None:
        """Not implemented yet."""
        raise typer.Exit(1)
