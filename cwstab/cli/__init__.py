"""The ``cwstab`` command line: a thin layer over the library.

Each command parses its options, calls one library function and prints a short summary.
cwstab's own errors become one line on stderr and exit code 2; nothing else is caught here
(a traceback then means a bug in cwstab, not bad input).
"""

from __future__ import annotations

import sys

import typer

from cwstab.errors import CwstabError


def build_app() -> typer.Typer:
    """Create the Typer application with every subcommand registered."""
    from cwstab.cli import compare, convert, design, identify, limit, report, simulate_log, sweep, tune

    app = typer.Typer(
        name="cwstab",
        help="Crosswind roll stabilisation: identify, design, compare and export estimation-based MPC.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )
    for module in (identify, simulate_log, convert, design, compare, report, sweep, limit, tune):
        module.register(app)
    return app


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the app, turning :class:`CwstabError` into one line and exit 2."""
    app = build_app()
    try:
        app(args=argv, prog_name="cwstab", standalone_mode=True)
    except CwstabError as exc:
        print(f"cwstab: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
