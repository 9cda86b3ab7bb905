"""`cwstab compare --sensors`: the comparison once per sensor set (real runs), its files and its one-line errors."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from cli_helpers import TINY_CONFIG
from cli_helpers import run_cli as _run

from cwstab.compare.sensor_outputs import HEADER, read_sensor_metrics
from cwstab.compare.sensor_sets import GRID_STABLE, STANDARD, sensor_set, split_specs
from cwstab.config import Settings, with_tau_max
from cwstab.errors import ConfigError
from cwstab.model import RollModel


@pytest.fixture
def cfg(tmp_path: Path) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(TINY_CONFIG, encoding="utf-8")
    return p


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.read_text(encoding="utf-8").splitlines()))


@pytest.mark.slow
def test_two_sets_side_by_side(tmp_path: Path, cfg: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two real comparisons: the `angle` set is today's comparison exactly; the gyro set differs; one table."""
    base = ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "mpc_constrained"]
    base += ["--workers", "1"]
    out, plain = tmp_path / "sens", tmp_path / "plain"
    code, stdout, err = _run([*base, "--sensors", "angle,angle+gyro@20Hz", "--out", str(out)], capsys)
    assert code == 0, err
    assert "angle+gyro@20Hz" in stdout  # the set column is never cut
    assert sorted(p.name for p in out.iterdir()) == [
        ".cwstab-manifest.json", "compare_sensors.md", "compare_sensors.png", "sensor_metrics.csv",
    ]  # fmt: skip
    text = (out / "sensor_metrics.csv").read_text(encoding="utf-8")
    assert tuple(text.splitlines()[0].split(",")) == HEADER
    rows = _rows(out / "sensor_metrics.csv")
    assert [r["sensor_set"] for r in rows] == ["angle", "angle+gyro@20Hz"]
    assert _run([*base, "--out", str(plain)], capsys)[0] == 0
    (today,) = _rows(plain / "metrics.csv")
    assert "sensor_set" not in today  # the plain comparison keeps its columns
    for col in ("settling_time_s", "peak_tip_m", "iae_m_s", "rms_tip_m", "max_torque_Nm"):
        assert rows[0][col] == today[col], col  # the paper's sensor: today's run, to the printed digit
    assert rows[1]["iae_m_s"] != rows[0]["iae_m_s"]  # the gyro's filter is another loop
    back = read_sensor_metrics(out / "sensor_metrics.csv")
    assert [n for n, _ in back] == ["angle", "angle+gyro@20Hz"]
    assert math.isclose(back[0][1].peak_tip_m, float(today["peak_tip_m"]))
    md = (out / "compare_sensors.md").read_text(encoding="utf-8")
    assert "gyro σ" in md
    assert "compare_sensors.png" in md
    # a second run of the plain comparison into the same directory leaves the sensor files (their own set)
    assert _run([*base, "--out", str(out)], capsys)[0] == 0
    assert (out / "sensor_metrics.csv").read_text(encoding="utf-8") == text
    assert (out / "metrics.csv").is_file()


@pytest.mark.parametrize(
    ("sets", "fragment"),
    [
        ("angle,nope", "--sensors 'nope': expected [2x]angle[+gyro]"),
        ("angle@15Hz", "--sensors 'angle@15Hz': sensors.imu[0].rate_hz: expected an integer multiple"),
        ("angle+gyro:gyro_sigma=0", "gyro_sigma: expected a finite number > 0, got '0'"),
        ("angle@20Hz:angle_sigma=-0.1", "angle_sigma: expected a finite number > 0"),
        ("angle+gyro:gyro_sigma=nan", "gyro_sigma: expected a finite number > 0"),
        ("angle:q=3", "q: only for a set read by the IMU estimator"),
        ("angle:speed=3", "expected KEY=VALUE with KEY one of angle_sigma"),
        ("missing.toml", "missing.toml: cannot read sensor set file"),
        (",", "--sensors: expected sensor sets"),
    ],
)
def test_bad_sets_one_line_nothing_written(
    tmp_path: Path, cfg: Path, capsys: pytest.CaptureFixture[str], sets: str, fragment: str
) -> None:
    out = tmp_path / "out"
    code, _, err = _run(
        ["compare", "--config", str(cfg), "--scenario", "tiny", "--sensors", sets, "--out", str(out)], capsys
    )
    assert code == 2
    assert err.startswith("cwstab: error: "), err
    assert fragment in err, err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_sensors_refused_with_design_or_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["compare", "--sensors", "angle", "--limit"], capsys)
    assert code == 2
    assert "--sensors: not with --limit" in err
    code, _, err = _run(["compare", "--sensors", "angle", "--design", str(tmp_path)], capsys)
    assert code == 2
    assert "--sensors: not with --design" in err


def test_file_set_and_named_set_settings(tmp_path: Path) -> None:
    """A file's [sensors] and [observer] replace the config's; a named gyro set gets the Kalman filter and the PX4
    gyro σ carried to its rate; a σ ≤ 0 in a file is the file's error."""
    s = Settings()
    f = tmp_path / "two.toml"
    f.write_text(
        '[[sensors.imu]]\nchannels = ["angle", "rate"]\nrate_hz = 50.0\nrate_sigma_deg_s = 0.05\n'
        '[observer]\nmethod = "kalman"\nsensors = "all"\nQ = [0.0, 0.0, 10.0]\n',
        encoding="utf-8",
    )
    got = sensor_set(str(f), s).settings
    assert got.sensors.imu[0].rate_hz == 50.0
    assert got.observer.Q == (0.0, 0.0, 10.0)
    assert got.observer.R == s.observer.R
    assert got.mpc == s.mpc
    named = sensor_set("2xangle+gyro@100Hz", s).settings
    assert len(named.sensors.imu) == 2
    assert named.observer.sensors == "all"
    assert named.observer.method == "kalman"
    assert (0.0, GRID_STABLE[(True, True)][1], GRID_STABLE[(True, True)][0]) == named.observer.Q
    assert math.isclose(named.sensors.imu[0].rate_sigma_deg_s, 0.0099 * math.sqrt(10.0))
    assert math.isclose(named.observer.R, math.radians(s.noise.imu_sigma_deg) ** 2)
    assert sensor_set("angle", s).settings.digest() == s.digest()  # the paper's set is the default settings
    rig = with_tau_max(s, 0.05)  # another plant: the wing's q, qv scaled as a torque and a rate-change variance
    got = sensor_set("angle+gyro", rig, RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)).settings.observer.Q
    assert math.isclose(got[2], 300.0 * (0.05 / 800.0) ** 2)
    assert math.isclose(got[1], 1e-6 * ((0.05 / 0.02) / (800.0 / RollModel.nominal().J)) ** 2)
    assert split_specs(["standard", "angle"]) == list(STANDARD)
    f.write_text("[[sensors.imu]]\nangle_sigma_deg = 0.0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"two\.toml: sensors\.imu\[0\]\.angle_sigma_deg"):
        sensor_set(str(f), s)
    f.write_text("[[sensors.imu]]\n[mpc]\nNp = 3\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"\[mpc\]: unknown section"):
        sensor_set(str(f), s)
