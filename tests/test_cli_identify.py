"""`cwstab identify` and `cwstab simulate-log` from the command line: outputs and one-line errors."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from cli_helpers import run_cli as _run

from cwstab.artifacts.model_toml import read_model_toml
from cwstab.cli import main

REPO = Path(__file__).resolve().parents[1]
HEADER = "time_s,roll_rad,motor_torque_Nm,disturbance_torque_Nm"


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("logs")
    made = {}
    for kind, seed, dur in (("weight", 1, "90"), ("steps", 2, "90"), ("prbs", 3, "40")):
        p = d / f"{kind}.csv"
        with pytest.raises(SystemExit) as info:
            main(
                [
                    "simulate-log",
                    str(p),
                    "--kind",
                    kind,
                    "--seed",
                    str(seed),
                    "--duration",
                    dur,
                    "--quant-deg",
                    "0.01",
                    "--bias-deg",
                    "0.1",
                ]
            )
        assert not info.value.code
        made[kind] = p
    return made


@pytest.mark.slow
def test_simulate_log_then_identify_writes_model_and_report(
    logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, rep = tmp_path / "model.toml", tmp_path / "rep"
    code, stdout, err = _run(
        [
            "identify",
            str(logs["weight"]),
            str(logs["steps"]),
            "--validate",
            str(logs["prbs"]),
            "--out",
            str(out),
            "--report",
            str(rep),
        ],
        capsys,
    )
    assert code == 0, err
    assert "Td" in stdout
    assert "validation" in stdout
    m = read_model_toml(out)
    assert pytest.approx(6374.5, rel=0.02) == m.J
    assert m.Td == pytest.approx(1.0, abs=0.02)
    assert (rep / "identify.md").is_file()
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert len(doc["source"]["logs"][0]["sha256"]) == 64


def test_weight_only_prints_delay_not_identifiable(
    logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "model.toml"
    code, stdout, _ = _run(["identify", str(logs["weight"]), "--out", str(out)], capsys)
    assert code == 0
    assert "delay not identifiable" in " ".join(stdout.split())
    assert read_model_toml(out).Td is None


def test_delay_and_bootstrap_options(logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "model.toml"
    code, _, err = _run(
        ["identify", str(logs["weight"]), "--delay", "1.0", "--bootstrap", "3", "--out", str(out)], capsys
    )
    assert code == 0, err
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert doc["model"]["Td"] == 1.0
    assert doc["bootstrap"]["replicates"] == 3


def test_column_mapping_option(tmp_path: Path, logs: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    text = (
        logs["steps"]
        .read_text(encoding="utf-8")
        .replace("roll_deg", "IMU_roll", 1)
        .replace("motor_torque_Nm", "cmd", 1)
    )
    p = tmp_path / "renamed.csv"
    p.write_text(text, encoding="utf-8")
    code, _, err = _run(["identify", str(p), "--columns", "roll_deg=IMU_roll,motor=cmd"], capsys)
    assert code == 0, err


def _rows(n: int = 200, Ts: float = 0.05) -> list[str]:
    return [f"{k * Ts:.4f},{0.001 * (k > 50)},{100.0 * (k > 40)},0" for k in range(n)]


BAD = {
    "missing_column": (
        ["time_s,roll_rad,disturbance_torque_Nm", *[f"{k},0,0" for k in range(50)]],
        "no column 'motor_torque_Nm'",
    ),
    "misnamed_column": (["time_s,roll,motor_torque_Nm", *[f"{k},0,0" for k in range(50)]], "no roll column"),
    "empty": ([""], "empty file"),
    "header_only": ([HEADER], "header only"),
    "non_numeric": ([HEADER, *_rows()[:10], "0.5,x1,0,0", *_rows()[11:]], "column 'roll_rad', row 11"),
    "nan": ([HEADER, *_rows()[:10], "0.5,nan,0,0", *_rows()[11:]], "row 11 .*not finite"),
    "inf": ([HEADER, *_rows()[:10], "0.5,0,inf,0", *_rows()[11:]], "column 'motor_torque_Nm', row 11"),
    "backwards": ([HEADER, *_rows()[:10], "0.1,0,0,0", *_rows()[11:]], "row 11 .*backwards"),
    "duplicate": ([HEADER, *_rows()[:10], "0.45,0,0,0", *_rows()[11:]], "row 11 .*duplicate"),
    "irregular": ([HEADER, *_rows()[:10], "0.51,0,0,0", *_rows()[11:]], "row 11 .*irregular sampling"),
    "gap": ([HEADER, *_rows()[:10], *_rows()[14:]], "row 11 .*gap"),
    "too_short": ([HEADER, *_rows()[:8]], "too short"),
    "no_excitation": ([HEADER, *[f"{k * 0.05:.4f},0.001,5,0" for k in range(400)]], "no excitation"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_exit_2_and_no_model(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines, pattern = BAD[case]
    p = tmp_path / f"{case}.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "model.toml"
    code, _, err = _run(["identify", str(p), "--out", str(out)], capsys)
    assert code == 2
    assert err.startswith("cwstab: error: ")
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    assert str(p) in err
    assert re.search(pattern, err), err
    assert not out.exists()
    assert not list(tmp_path.glob(".model.toml*"))


def test_log_too_short_for_the_dynamics(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, out = tmp_path / "short.csv", tmp_path / "model.toml"
    code, _, _ = _run(
        ["simulate-log", str(p), "--kind", "steps", "--duration", "6", "--hold-min", "1", "--hold-max", "2"], capsys
    )
    code, _, err = _run(["identify", str(p), "--out", str(out)], capsys)
    assert code == 2
    assert "too short for the dynamics" in err
    assert err.count("\n") == 1
    assert not out.exists()


def test_resample_option_warns_and_fits(
    logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = logs["steps"].read_text(encoding="utf-8").splitlines()
    t, *rest = lines[101].split(",")
    lines[101] = ",".join([f"{float(t) + 0.004:.6g}", *rest])
    p = tmp_path / "jitter.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    code, _, err = _run(["identify", str(p)], capsys)
    assert code == 2
    assert "--resample" in err
    code, _, err = _run(["identify", str(p), "--resample"], capsys)
    assert code == 0
    assert "cwstab: warning:" in err
    assert "resampled" in err


def test_bad_option_values_are_one_line(logs: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["identify", str(logs["weight"]), "--method", "arx"], capsys)
    assert code == 2
    assert "method" in err
    code, _, err = _run(["identify", str(logs["weight"]), "--columns", "spin=x"], capsys)
    assert code == 2
    assert "--columns" in err
    code, _, err = _run(["simulate-log", "x.csv", "--rate", "5000"], capsys)
    assert code == 2
    assert "rate_hz" in err


def test_help_texts(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in ("identify", "simulate-log"):
        code, out, _ = _run([cmd, "--help"], capsys)
        assert code == 0
        assert "--" in out


@pytest.mark.slow
def test_console_script_error_has_no_traceback(tmp_path: Path) -> None:
    p = tmp_path / "empty.csv"
    p.write_text("", encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-c", "from cwstab.cli import main; main()", "identify", str(p)],
        capture_output=True,
        text=True,
        cwd=REPO,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "empty file" in proc.stderr


def test_bundled_data_logs_are_valid_and_identify(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data = REPO / "data"
    csvs = sorted(data.glob("*.csv"))
    assert csvs, "data/ has no logs"
    out = tmp_path / "model.toml"
    code, _, err = _run(["identify", *map(str, csvs), "--out", str(out)], capsys)
    assert code == 0, err
    m = read_model_toml(out)
    assert pytest.approx(6374.5, rel=0.02) == m.J
    assert pytest.approx(25489.0, rel=0.02) == m.K
    assert pytest.approx(3000.0, rel=0.02) == m.B
    assert m.Td == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_cli_rig_log_that_starts_at_the_step_with_lag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import tomllib

    log, out = tmp_path / "rig.csv", tmp_path / "rig.toml"
    argv = ["simulate-log", str(log), "--kind", "steps", "--rate", "1000", "--quant-mrad", "3", "--start-at-step"]
    code, _, _ = _run([*argv, "--Tm", "0.05", "--motor-nm", "800", "--duration", "120"], capsys)
    assert code == 0
    code, text, _ = _run(["identify", str(log), "--initial", "auto", "--out", str(out)], capsys)
    assert code == 0, text
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert doc["model"]["Tm"] == pytest.approx(0.05, rel=0.2)
    assert doc["identifiability"]["initial:rig.csv"].startswith("rest (auto:")
    assert doc["covariance"]["names"] == ["J", "K", "B", "Td", "Tm"]
    code, _, err = _run(["identify", str(log), "--initial", "sideways"], capsys)
    assert code == 2
    assert "initial" in err
