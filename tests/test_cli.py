"""Every command and every option of the CLI is documented; errors are one line, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer
import typer.core
from cli_helpers import run_cli
from test_cli_help import COMMANDS

from cwstab.cli import build_app

EXPECTED = set(COMMANDS)  # the one list of the commands: tests/test_cli_help.py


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


@pytest.mark.slow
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


def test_compare_needs_a_delay_for_a_model_without_td(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "model.toml"
    model.write_text("[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\n")
    cfg = tmp_path / "short.toml"
    cfg.write_text('[scenarios.short]\nkind = "weight_steps"\nduration_s = 5.0\ntimes_s = [1.0]\nweights_lb = [15.0]\n')
    base = ["compare", "--model", str(model), "--config", str(cfg), "--scenario", "short", "--controller", "pid"]
    code, _, err = run_cli(base, capsys)
    assert code == 2
    assert "has no Td" in err
    assert "--delay" in err
    code, out, _ = run_cli([*base, "--delay", "1.0"], capsys)
    assert code == 0
    assert "short" in out
