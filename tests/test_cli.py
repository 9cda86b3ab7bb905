"""Every command and every option of the CLI is documented; errors are one line, never a traceback."""

from __future__ import annotations

import subprocess
import sys

import typer
import typer.core

from cwstab.cli import build_app

EXPECTED = {"identify", "simulate-log", "design", "compare", "report"}


def test_every_command_and_option_has_help() -> None:
    group = typer.main.get_command(build_app())
    assert isinstance(group, typer.core.TyperGroup)
    assert set(group.commands) == EXPECTED
    for name, cmd in group.commands.items():
        assert (cmd.help or "").strip(), f"{name}: no help text"
        for p in cmd.params:
            if p.name == "help":
                continue
            text = getattr(p, "help", None)
            assert (text or "").strip(), f"{name} {p.name}: no help text"


def test_cwstab_error_is_one_line_without_traceback() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "cwstab.cli", "compare", "--scenario", "no_such_scenario"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("cwstab: error: ")
    assert "no_such_scenario" in lines[0]
    assert "Traceback" not in res.stderr
