"""The ``cwstab`` command line: a thin layer over the library.

Each command parses its options, calls one library function and prints a short summary.
cwstab's own errors and the command-line usage errors (an unknown option, a missing argument,
a value of the wrong type) become one line on stderr, ``cwstab: error: ...``, and exit code 2;
nothing else is caught here (a traceback then means a bug in cwstab, not bad input).
Python warnings raised while a command runs (e.g. numpy's RuntimeWarning) are collected: after
an error only the error line is printed; after success each distinct warning is printed once,
as ``cwstab: warning: ...``, after the command's output.
"""

import sys
import warnings
from typing import Annotated, Any

import typer

# typer bundles click; its exception classes are only exported from the bundled module
from typer._click.core import Context
from typer._click.exceptions import ClickException, NoArgsIsHelpError, UsageError

from cwstab.errors import CwstabError


class _Group(typer.core.TyperGroup):
    """Typer's command group, whose own ``--help`` flag skips typer's pydantic coercion when not given.

    Typer builds a pydantic adapter to coerce the group's unset ``--help`` (None) on the way to any
    subcommand: 0.5 s of imports for ``cwstab <cmd> --help``. A flag needs no coercion: its runtime
    parameter is typer's pass-through one (typer is pinned by uv.lock; ``bench/bench_cli.py`` and
    tests/test_cli_imports.py notice if this stops working).
    """

    def get_help_option(self, ctx: Context) -> Any:
        opt = super().get_help_option(ctx)
        if opt is not None and getattr(opt, "_runtime_param", False) is None:
            from typer._coercion import PassThroughRuntimeParam

            td = opt.type_descriptor
            opt._runtime_param = PassThroughRuntimeParam(annotation=td.annotation, parameter_info=td.parameter_info)
        return opt


def _version(value: bool) -> None:
    """``--version``: print ``cwstab <version>`` and exit."""
    if value:
        from cwstab import __version__

        typer.echo(f"cwstab {__version__}")
        raise typer.Exit()


def build_app() -> typer.Typer:
    """Create the Typer application with every subcommand registered.

    The command modules import only typer at module level (their work is imported inside the command
    functions), so building the app, ``--help`` and ``--version`` cost little more than typer itself.
    The help is click's plain text (``rich_markup_mode=None``): option texts quote ``[section]`` tables
    and ``[a, b]`` intervals, which Rich markup would swallow.
    """
    from cwstab.cli import (
        compare,
        config,
        convert,
        design,
        fetch_daqp,
        identify,
        limit,
        report,
        run,
        simulate_log,
        sweep,
        tune,
    )

    app = typer.Typer(
        name="cwstab",
        help="Crosswind roll stabilisation: identify, design, compare and export estimation-based MPC.",
        epilog="Run `cwstab COMMAND --help` for a command's options and examples (docs/cli.md).",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,
        cls=_Group,
    )

    @app.callback()
    def _root(
        version: Annotated[
            bool,
            typer.Option("--version", help="Print `cwstab <version>` and exit.", callback=_version, is_eager=True),
        ] = False,
    ) -> None:
        """Crosswind roll stabilisation: identify, design, compare and export estimation-based MPC."""

    for module in (
        identify,
        simulate_log,
        convert,
        design,
        config,
        compare,
        report,
        sweep,
        limit,
        tune,
        fetch_daqp,
        run,
    ):
        module.register(app)
    return app


def one_line(text: str) -> str:
    """``text`` on one line: line breaks (e.g. in a user's file name) shown as ``\\n``."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


def fail(message: str) -> None:
    """Print ``cwstab: error: message`` as one line on stderr and exit 2."""
    print(f"cwstab: error: {one_line(message)}", file=sys.stderr)
    raise SystemExit(2)


def usage_message(exc: UsageError) -> str:
    """A usage error as ``command: what is wrong; see cwstab command --help``."""
    ctx = exc.ctx
    path = ctx.command_path if ctx is not None else "cwstab"
    where = path.removeprefix("cwstab").strip()
    msg = " ".join(exc.format_message().split())
    return f"{where}: {msg} (see `{path} --help`)" if where else f"{msg} (see `cwstab --help`)"


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the app; cwstab and usage errors become one line and exit 2."""
    app = build_app()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            rv = app(args=argv, prog_name="cwstab", standalone_mode=False)
        except CwstabError as exc:
            fail(str(exc))
        except NoArgsIsHelpError as exc:  # bare `cwstab`: the help, as the usage error it is
            print(exc.format_message(), file=sys.stderr)
            raise SystemExit(2) from None
        except UsageError as exc:
            fail(usage_message(exc))
        except ClickException as exc:
            fail(exc.format_message())
    seen: set[str] = set()
    for w in caught:
        text = one_line(f"{w.category.__name__}: {w.message}")
        if text not in seen:
            seen.add(text)
            print(f"cwstab: warning: {text}", file=sys.stderr)
    raise SystemExit(rv if isinstance(rv, int) else 0)  # as click's standalone mode: always exit
