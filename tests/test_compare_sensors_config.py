"""``[compare] sensors``: the config key runs what ``compare --sensors`` runs; the option replaces it; bad sets are one
line naming the key, nothing written; ``config --dump`` shows it; it is not part of a design."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from cli_helpers import TINY_CONFIG, run_cli

from cwstab.config import CompareSettings, Settings, load_settings
from cwstab.errors import ConfigError

BASE = ["--scenario", "tiny", "--controller", "pid", "--workers", "1"]


def _config(tmp_path: Path, sets: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(TINY_CONFIG + f"\n[compare]\nsensors = {sets}\n", encoding="utf-8")
    return p


@pytest.mark.slow
def test_the_config_key_is_the_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    keyed = _config(tmp_path, '["angle", "angle+gyro@20Hz"]')
    plain = tmp_path / "plain.toml"
    plain.write_text(TINY_CONFIG, encoding="utf-8")
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    code, _, err = run_cli(["compare", "--config", str(keyed), *BASE, "--out", str(a)], capsys)
    assert code == 0, err
    code, _, err = run_cli(
        ["compare", "--config", str(plain), *BASE, "--sensors", "angle,angle+gyro@20Hz", "--out", str(b)], capsys
    )
    assert code == 0, err
    rows = _rows(a)
    assert rows == _rows(b)  # every column but the step's wall time
    assert [r["sensor_set"] for r in rows] == ["angle", "angle+gyro@20Hz"]
    # the option replaces the key
    code, _, err = run_cli(["compare", "--config", str(keyed), *BASE, "--sensors", "angle", "--out", str(c)], capsys)
    assert code == 0, err
    assert [r["sensor_set"] for r in _rows(c)] == ["angle"]


def _rows(out: Path) -> list[dict[str, str]]:
    """sensor_metrics.csv without the wall-time columns (step_ms_*: measured, never equal twice)."""
    with (out / "sensor_metrics.csv").open(encoding="utf-8") as f:
        return [{k: v for k, v in r.items() if not k.startswith("step_ms")} for r in csv.DictReader(f)]


@pytest.mark.parametrize(
    ("sets", "fragment"),
    [
        ('["angle", "nope"]', "compare.sensors 'nope': expected [2x]angle[+gyro]"),
        ('["angle@15Hz"]', "compare.sensors 'angle@15Hz': sensors.imu[0].rate_hz: expected an integer multiple"),
        ('["missing.toml"]', "compare.sensors: missing.toml: cannot read sensor set file"),
        ('[","]', "compare.sensors: expected sensor sets"),
        ('"angle"', "compare.sensors: expected a list, got 'angle'"),
        ('[""]', "compare.sensors[0]: expected a sensor set"),
        ("[1]", "compare.sensors[0]: expected a string"),
    ],
)
def test_a_bad_key_is_one_line_naming_it_and_nothing_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sets: str, fragment: str
) -> None:
    cfg = _config(tmp_path, sets)
    out = tmp_path / "out"
    code, _, err = run_cli(["compare", "--config", str(cfg), *BASE, "--out", str(out)], capsys)
    assert code == 2, err
    assert err.startswith(f"cwstab: error: {cfg}: "), err
    assert fragment in err, err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_the_key_is_refused_with_limit_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, '["angle"]')
    code, _, err = run_cli(["compare", "--config", str(cfg), *BASE, "--limit", "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert f"{cfg}: compare.sensors: not with --limit" in err
    assert not (tmp_path / "o").exists()


def test_dump_shows_the_key_and_a_design_does_not_hold_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, '["angle", "angle+gyro@100Hz"]')
    code, out, err = run_cli(["config", "--dump", "--config", str(cfg)], capsys)
    assert code == 0, err
    (row,) = [line for line in out.splitlines() if line.startswith("compare.sensors")]
    assert "['angle', 'angle+gyro@100Hz']" in row
    s = load_settings(cfg)
    assert s.compare == CompareSettings(sensors=("angle", "angle+gyro@100Hz"))
    assert "compare" not in s.to_dict()  # what is compared is not what is designed: the digest is the same
    assert s.digest() == load_settings(tmp_path / "c.toml").digest()
    assert Settings().compare.sensors == ()
    with pytest.raises(ConfigError, match=r"^compare\.sensors\[0\]"):
        CompareSettings(sensors=(" ",))
