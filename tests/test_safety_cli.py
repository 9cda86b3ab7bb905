"""Issue 8's CLI defects (design/compare/report side): each input is refused in one line, fast."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import typer
from cli_helpers import run_cli

import cwstab.cli
from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.errors import ConfigError, SimulationError
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import builtin_scenarios

SHORT = "[scenarios.tiny]\nkind = 'weight_steps'\nduration_s = 2.0\ntimes_s = [0.5]\nweights_lb = [15.0]\n"


def _one_line(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1, err
    assert err.startswith("cwstab: error: "), err
    for n in needles:
        assert n in err, err


@pytest.mark.parametrize(
    ("model", "needles"),
    [
        ("J = 6374.5\nK = 1e308\nB = 3000.0\nTd = 1.0\n", ("[model].K", "<= 1e+10")),
        ("J = 1e-300\nK = 25489.0\nB = 3000.0\nTd = 1.0\n", ("[model].J", ">= 1e-12")),
        ("J = 6374.5\nK = 25489.0\nB = 1e300\nTd = 1.0\n", ("[model].B",)),
        # a 1e8 rad/s mode: the scaled Ts stops at mpc.Ts's 1e-4 s (a 1 s delay would be refused first, as Td)
        ("J = 1e-6\nK = 1e10\nB = 0.0\nTd = 0.001\n", ("K/J", "sqrt(K/J)·Ts <= 100")),
    ],
)
def test_extreme_model_values_are_refused_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], model: str, needles: tuple[str, ...]
) -> None:
    """Issue 8: K = 1e308, J = 1e-300 gave LinAlgError / ZeroDivisionError tracebacks."""
    m = tmp_path / "m.toml"
    m.write_text("[model]\n" + model)
    code, _, err = run_cli(["design", str(m), "--out", str(tmp_path / "out")], capsys)
    _one_line(code, err, *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("cfg", "needles"),
    [
        ("[wing]\ntau_max_Nm = 1e-300\n", ("wing.tau_max_Nm", "accepted range [1e-09, 1e+38]")),
        ("[mpc]\nq_theta = 1e308\n", ("mpc.q_theta", "<= 1e+30")),
        ("[mpc]\nr_torque = 1e308\n", ("mpc.r_torque",)),
        ("[pid]\nKp = 1e308\n", ("pid.Kp",)),
        ("[observer]\nmethod = 'kalman'\nQ = [1e-4, 0.15, 1e308]\n", ("observer.Q[2]",)),
    ],
)
def test_extreme_settings_are_refused_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cfg: str, needles: tuple[str, ...]
) -> None:
    """Issue 8: tau_max_Nm = 1e-300 / a weight of 1e308 gave ZeroDivisionError, LinAlgError, RuntimeWarnings."""
    c = tmp_path / "c.toml"
    c.write_text(cfg)
    code, _, err = run_cli(["design", "--config", str(c), "--out", str(tmp_path / "out")], capsys)
    _one_line(code, err, *needles)


def test_a_scenario_weight_that_overflows_is_an_error_not_a_metric(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 8: a scenario weight overflowing ran with exit 0, NaN trajectories and settle time 0."""
    c = tmp_path / "c.toml"
    c.write_text(SHORT.replace("[15.0]", "[1e307]"))
    code, out, err = run_cli(["compare", "--config", str(c), "--scenario", "tiny", "--controller", "pid"], capsys)
    _one_line(code, err, "scenarios.tiny.weights_lb", "±1e+06")
    assert "tiny" not in out


def test_a_diverged_run_raises_instead_of_giving_metrics() -> None:
    """The last line of defence: a trajectory that becomes non-finite is a SimulationError."""
    s = Settings()
    ctrl = build_controllers(RollModel(), s, ["pid"])["pid"]
    plant = make_plant(RollModel(), s, ctrl.Ts)
    plant.Phi = np.eye(2) * 1e200  # type: ignore[attr-defined]  # an exploding plant
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(SimulationError, match=r"scenario 'step_15lb', controller 'pid': the simulation diverged"):
            simulate(ctrl, plant, builtin_scenarios()["step_15lb"], s)


def test_a_wind_torque_beyond_floats_is_a_config_error() -> None:
    sc = builtin_scenarios()["step_15lb"]
    s = Settings()
    ctrl = build_controllers(RollModel(), s, ["pid"])["pid"]
    big = type(sc.disturbance)(sc.disturbance.times_s, np.array([1e308]))  # type: ignore[call-arg]
    sc2 = type(sc)(sc.name, sc.duration_s, big)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(ConfigError, match=r"wind torque is not finite"):
            simulate(ctrl, make_plant(RollModel(), s, ctrl.Ts), sc2, s)


@pytest.mark.parametrize(
    ("delay", "needle"), [("1e6", "--delay: expected <= 60"), ("30", "Td: expected <= 50 samples")]
)
def test_huge_delays_are_refused_fast(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], delay: str, needle: str
) -> None:
    """Issue 8: --delay 1e6 tried to allocate terabytes, --delay 30 ran for minutes."""
    t0 = time.perf_counter()
    code, _, err = run_cli(["design", "--out", str(tmp_path / "o"), "--delay", delay], capsys)
    _one_line(code, err, needle)
    c = tmp_path / "c.toml"
    c.write_text(SHORT)
    code, _, err = run_cli(["compare", "--config", str(c), "--scenario", "tiny", "--delay", delay], capsys)
    _one_line(code, err, needle)
    assert time.perf_counter() - t0 < 20.0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["compare", "--bogus"], "compare: No such option: --bogus"),
        (["tune"], "tune: Missing option '--storage'"),  # a bare design runs (issue 20); tune needs a storage
        (["compare", "--delay", "abc"], "Invalid value for '--delay'"),
        (["report", "--model", "m.toml"], "report: Missing option"),
        (["nosuchcommand"], "No such command"),
    ],
)
def test_usage_errors_are_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    """Issue 8: Typer printed its boxed multi-line usage text."""
    code, _, err = run_cli(argv, capsys)
    _one_line(code, err, needle)
    assert "╭" not in err


def test_warnings_are_never_printed_before_the_error_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 8: RuntimeWarning lines came before the error line, so it was no longer one line."""
    real = cwstab.cli.build_app

    def app_with_a_warning_command() -> typer.Typer:
        app = real()

        @app.command("warn-then-fail")
        def _cmd(fail: bool = True) -> None:
            np.float64(1e308) * np.float64(10.0)  # a real RuntimeWarning: overflow
            if fail:
                raise ConfigError("x: expected something else")

        return app

    monkeypatch.setattr(cwstab.cli, "build_app", app_with_a_warning_command)
    code, _, err = run_cli(["warn-then-fail"], capsys)
    _one_line(code, err, "x: expected something else")
    code, _, err = run_cli(["warn-then-fail", "--no-fail"], capsys)
    assert code == 0
    assert err.startswith("cwstab: warning: RuntimeWarning: overflow")


def test_report_out_may_not_be_an_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "m.toml").write_text("[model]\nJ = 1.0\nK = 1.0\nB = 1.0\n")
    (tmp_path / "d").mkdir()
    (tmp_path / "c").mkdir()
    argv = ["report", "--model", str(tmp_path / "m.toml"), "--design", str(tmp_path / "d")]
    code, _, err = run_cli([*argv, "--compare", str(tmp_path / "c"), "--out", str(tmp_path / "c")], capsys)
    _one_line(code, err, "--out is also an input")
