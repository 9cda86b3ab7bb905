"""``cwstab fetch-daqp``: DAQP's pinned C sources, which the exported constrained controller is built with."""

from pathlib import Path
from typing import Annotated

import typer

from cwstab.cli.options import examples

DestArg = Annotated[
    Path,
    typer.Argument(help="Directory to unpack the sources into (its csrc/ holds the C; make uses build/daqp-src)."),
]

EPILOG = examples("cwstab fetch-daqp build/daqp-src", "cwstab fetch-daqp /opt/daqp")


def register(app: typer.Typer) -> None:
    """Register the command on ``app``."""

    @app.command("fetch-daqp", epilog=EPILOG)
    def fetch_daqp_cmd(dest: DestArg) -> None:
        """Download DAQP's pinned source release (MIT) from PyPI, check its SHA-256 and unpack it.

        The exported constrained controller (`cwstab design --c`) compiles DAQP's C; cwstab never ships
        it. An existing complete unpack is kept (nothing is downloaded). For sources outside build/daqp-src
        set CWSTAB_DAQP_SRC to the printed csrc directory."""
        from cwstab.export.c_build import fetch_daqp_sources

        typer.echo(str(fetch_daqp_sources(dest)))
