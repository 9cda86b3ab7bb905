"""Issue 20: every ``--help`` renders all its words, states defaults, ends with examples that parse; one
name per concept (``--model``, ``--tau-max``, ``--imu-sigma-deg``); ``--version``."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer
from cli_helpers import run_cli

import cwstab
from cwstab.cli import build_app

COMMANDS = (
    "identify",
    "simulate-log",
    "convert",
    "design",
    "config",
    "compare",
    "report",
    "sweep",
    "limit",
    "tune",
    "fetch-daqp",
    "run",
)
TAU_MAX_COMMANDS = ("design", "compare", "sweep", "limit", "tune")


def _group() -> typer.core.TyperGroup:
    group = typer.main.get_command(build_app())
    assert isinstance(group, typer.core.TyperGroup)
    return group


def _help(argv: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv("COLUMNS", "200")
    code, out, err = run_cli(argv, capsys)
    assert code == 0, err
    assert err == ""
    return out


def _squash(text: str) -> str:
    return re.sub(r"\s+", "", text)


def test_commands_are_the_expected_ones() -> None:
    assert set(_group().commands) == set(COMMANDS)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_renders_every_word_of_every_option(
    cmd: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    text = _help([cmd, "--help"], capsys, monkeypatch)
    flat = _squash(text)
    for p in _group().commands[cmd].params:
        if getattr(p, "hidden", False) or p.name == "help":
            continue
        help_text = getattr(p, "help", None) or ""
        assert _squash(help_text) in flat, (cmd, p.name, help_text)  # no word (e.g. a [section]) lost
    assert "(default: )" not in text
    assert not re.search(r"\(\s", text), "a '( ' where a [word] was eaten"
    assert not re.search(r"\s\)", text), "a ' )' where a [word] was eaten"
    for line in text.splitlines():
        row = line.strip()
        if line.startswith("  ") and not line.startswith("   "):  # a row: drop its name column
            row = re.split(r"\s{2,}", row, maxsplit=1)[-1]
        row = re.sub(r"\s{2}\[(default:|required).*$", "", row)  # typer's own [default: ...] column
        assert "  " not in row, (cmd, line)


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_ends_with_examples_that_use_real_options(
    cmd: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    text = _help([cmd, "--help"], capsys, monkeypatch)
    head, sep, tail = text.partition("\n  Examples:\n")
    assert sep, f"{cmd}: no Examples section"
    lines = [ln.strip() for ln in tail.strip().splitlines()]
    assert 2 <= len(lines) <= 4, lines
    names = {o for p in _group().commands[cmd].params for o in (*p.opts, *p.secondary_opts)}
    for line in lines:
        argv = shlex.split(line)
        assert argv[:2] == ["cwstab", cmd], line
        unknown = [a for a in argv if a.startswith("--") and a not in names]
        assert not unknown, (line, unknown)
    assert "--help" in head  # the examples come after the options


def test_root_help_and_version(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    text = _help(["--help"], capsys, monkeypatch)
    assert "--version" in text
    for cmd in COMMANDS:
        assert f"  {cmd} " in text
    assert _help(["--version"], capsys, monkeypatch) == f"cwstab {cwstab.__version__}\n"


def test_options_without_a_value_default_state_their_default() -> None:
    """An option whose default is None (typer shows nothing) says in its text what happens without it."""
    for name, cmd in _group().commands.items():
        for p in cmd.params:
            if p.name == "help" or getattr(p, "hidden", False) or p.required or p.default not in (None, ()):
                continue
            if getattr(p, "is_flag", False):
                continue
            assert "default" in (getattr(p, "help", "") or ""), (name, p.name)


def test_one_name_per_concept() -> None:
    cmds = _group().commands
    for name in TAU_MAX_COMMANDS:
        assert any("--tau-max" in p.opts for p in cmds[name].params), name
    for name in ("design", "compare", "sweep", "limit", "tune", "simulate-log"):
        assert any("--model" in p.opts for p in cmds[name].params), name
    for name in ("sweep", "simulate-log"):
        assert any("--imu-sigma-deg" in p.opts for p in cmds[name].params), name
    visible = {o for c in cmds.values() for p in c.params if not getattr(p, "hidden", False) for o in p.opts}
    assert "--noise-deg" not in visible  # the old spelling is hidden, still accepted (below)


def test_quoted_defaults_match_the_library() -> None:
    """The help texts quote a few defaults without importing the library (for a fast --help)."""
    from cwstab.cli.compare import CONTROLLERS_HELP
    from cwstab.cli.identify import ROLL_DEFAULT
    from cwstab.cli.limit import DEFAULT_NOISE_MARGIN
    from cwstab.cli.options import CONFIG_DEFAULTS
    from cwstab.cli.simulate_log import KINDS
    from cwstab.config import Settings
    from cwstab.controllers.registry import CONTROLLER_NAMES
    from cwstab.limit import DEFAULT_NOISE_MARGIN as LIB_MARGIN
    from cwstab.simlog import KINDS as LIB_KINDS
    from cwstab.ulog import ROLL_DEFAULT as LIB_ROLL

    assert CONTROLLERS_HELP == CONTROLLER_NAMES
    assert (ROLL_DEFAULT, DEFAULT_NOISE_MARGIN, KINDS) == (LIB_ROLL, LIB_MARGIN, LIB_KINDS)
    s = Settings()
    for key, value in CONFIG_DEFAULTS.items():
        section, field = key.split(".")
        assert getattr(getattr(s, section), field) == value, key


def test_noise_deg_is_the_deprecated_imu_sigma_deg(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["simulate-log", "--duration", "20", "--seed", "4"]
    code, _, err = run_cli([*base, str(tmp_path / "new.csv"), "--imu-sigma-deg", "0.3"], capsys)
    assert code == 0, err
    code, _, err = run_cli([*base, str(tmp_path / "old.csv"), "--noise-deg", "0.3"], capsys)
    assert code == 0, err
    assert err == "cwstab: warning: --noise-deg is deprecated; use --imu-sigma-deg\n"
    new, old = ((tmp_path / n).read_text() for n in ("new.csv", "old.csv"))
    assert new == old
    code, _, _ = run_cli([*base, str(tmp_path / "quiet.csv"), "--imu-sigma-deg", "0.0"], capsys)
    assert (tmp_path / "quiet.csv").read_text() != new  # the option reaches the noise


@pytest.mark.parametrize("cmd", TAU_MAX_COMMANDS)
def test_tau_max_is_checked_in_every_command(cmd: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--storage", f"sqlite:///{tmp_path / 't.db'}", "--out", str(tmp_path / "t")] if cmd == "tune" else []
    code, _, err = run_cli([cmd, *extra, "--tau-max", "-5"], capsys)
    assert code == 2
    assert err.startswith("cwstab: error: --tau-max: "), err
    assert err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_tau_max_reaches_the_simulation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[scenarios.tiny]\nkind = 'weight_steps'\nduration_s = 6.0\ntimes_s = [1.0]\nweights_lb = [15.0]\n")
    peaks = []
    for extra in ([], ["--tau-max", "50"]):
        out = tmp_path / f"out{len(extra)}"
        argv = ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "mpc_unconstrained"]
        code, _, err = run_cli([*argv, "--out", str(out), *extra], capsys)
        assert code == 0, err
        header, row = (out / "metrics.csv").read_text().splitlines()[:2]
        peaks.append(float(row.split(",")[header.split(",").index("max_torque_Nm")]))
    assert peaks[0] > 50.0
    assert peaks[1] <= 50.0 + 1e-9
