"""The log loader: every bad input is one LogError line naming file, column and row."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cwstab.errors import LogError
from cwstab.logs import LogWarning, load_log, parse_columns
from cwstab.units import G0, LB_KG

HEADER = "time_s,roll_rad,motor_torque_Nm,disturbance_torque_Nm"


def _rows(n: int = 50, Ts: float = 0.02) -> list[str]:
    return [f"{k * Ts:.6f},{0.001 * np.sin(k / 5):.6g},{100.0 * (k > 10):g},0" for k in range(n)]


def _write(tmp_path: Path, lines: list[str], name: str = "log.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def test_good_log_is_uniform_and_si(tmp_path: Path) -> None:
    log = load_log(_write(tmp_path, [HEADER, *_rows()]))
    assert log.n == 50
    assert log.Ts == pytest.approx(0.02)
    assert np.allclose(np.diff(log.t), 0.02)
    assert log.tau_m[20] == 100.0
    assert len(log.sha256) == 64


def test_roll_deg_and_weight_columns_are_converted(tmp_path: Path) -> None:
    lines = ["time_s,roll_deg,motor_torque_Nm,weight_lb,weight_kg"]
    lines += [f"{k * 0.1:.3f},1.0,0,15,2" for k in range(30)]
    log = load_log(_write(tmp_path, lines), arm_m=5.5)
    assert log.theta[0] == pytest.approx(np.deg2rad(1.0))
    assert log.tau_d[0] == pytest.approx((15 * LB_KG + 2.0) * G0 * 5.5)


def test_column_mapping(tmp_path: Path) -> None:
    lines = ["t,IMU_roll,cmd"] + [f"{k * 0.1:.3f},0.5,{k % 7}" for k in range(30)]
    cols = parse_columns("time=t,roll_deg=IMU_roll,motor=cmd")
    log = load_log(_write(tmp_path, lines), cols)
    assert log.theta[3] == pytest.approx(np.deg2rad(0.5))
    assert log.tau_m[3] == 3.0


@pytest.mark.parametrize("spec", ["roll", "roll=", "spin=IMU"])
def test_bad_column_spec(spec: str) -> None:
    with pytest.raises(LogError, match="--columns"):
        parse_columns(spec)


def _bad(tmp_path: Path, lines: list[str], match: str, **kw: object) -> str:
    p = _write(tmp_path, lines)
    with pytest.raises(LogError, match=match) as info:
        load_log(p, **kw)  # type: ignore[arg-type]
    msg = str(info.value)
    assert "\n" not in msg
    assert str(p) in msg
    return msg


def test_missing_column(tmp_path: Path) -> None:
    msg = _bad(tmp_path, ["time_s,roll_rad"] + [f"{k},0" for k in range(30)], "no column 'motor_torque_Nm'")
    assert "found: time_s, roll_rad" in msg


def test_misnamed_roll_column(tmp_path: Path) -> None:
    _bad(tmp_path, ["time_s,rol_rad,motor_torque_Nm"] + [f"{k},0,0" for k in range(30)], "no roll column")


def test_mapped_column_absent(tmp_path: Path) -> None:
    _bad(tmp_path, [HEADER, *_rows()], "no roll column 'IMU' \\(found", columns={"roll": "IMU"})


def test_empty_file(tmp_path: Path) -> None:
    _bad(tmp_path, [""], "empty file")


def test_header_only(tmp_path: Path) -> None:
    _bad(tmp_path, [HEADER], "header only")


def test_non_numeric_cell(tmp_path: Path) -> None:
    rows = _rows()
    rows[6] = "0.12,abc,0,0"
    msg = _bad(tmp_path, [HEADER, *rows], "column 'roll_rad', row 7 \\(line 8\\)")
    assert "'abc' is not a number" in msg


@pytest.mark.parametrize("cell", ["nan", "inf", "-Infinity"])
def test_nan_inf(tmp_path: Path, cell: str) -> None:
    rows = _rows()
    rows[4] = f"0.08,0,{cell},0"
    _bad(tmp_path, [HEADER, *rows], "column 'motor_torque_Nm', row 5 .*not finite")


def test_ragged_row(tmp_path: Path) -> None:
    rows = _rows()
    rows[3] = "0.06,0"
    _bad(tmp_path, [HEADER, *rows], "row 4 \\(line 5\\) has 2 fields")


def test_time_backwards(tmp_path: Path) -> None:
    rows = _rows()
    rows[10], rows[11] = rows[11], rows[10]
    _bad(tmp_path, [HEADER, *rows], "column 'time_s', row 12 .*time goes backwards")


def test_duplicate_timestamp(tmp_path: Path) -> None:
    rows = _rows()
    rows[10] = rows[9]
    _bad(tmp_path, [HEADER, *rows], "row 11 .*duplicate timestamp")


def test_irregular_sampling(tmp_path: Path) -> None:
    rows = _rows()
    rows[20] = "0.409,0,100,0"  # 0.40 + 9 ms
    _bad(tmp_path, [HEADER, *rows], "row 21 .*irregular sampling.*--resample")


def test_irregular_sampling_resampled_with_warning(tmp_path: Path) -> None:
    rows = _rows()
    rows[20] = "0.409,0,100,0"
    with pytest.warns(LogWarning, match="resampled"):
        log = load_log(_write(tmp_path, [HEADER, *rows]), resample=True)
    assert np.allclose(np.diff(log.t), log.Ts)
    assert log.notes


def test_small_jitter_is_accepted(tmp_path: Path) -> None:
    rows = [f"{k * 0.001 + 1e-8 * (k % 3):.9f},0,{k},0" for k in range(100)]
    log = load_log(_write(tmp_path, [HEADER, *rows]))
    assert log.Ts == pytest.approx(0.001, rel=1e-6)


def test_gap(tmp_path: Path) -> None:
    rows = _rows()
    del rows[20:25]
    _bad(tmp_path, [HEADER, *rows], "row 21 .*gap of 0.12 s")


def test_gap_not_interpolated_even_with_resample(tmp_path: Path) -> None:
    rows = _rows()
    del rows[20:25]
    _bad(tmp_path, [HEADER, *rows], "gap", resample=True)


def test_too_short(tmp_path: Path) -> None:
    _bad(tmp_path, [HEADER, *_rows(5)], "too short, 5 data rows")


def test_unreadable(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="cannot read log"):
        load_log(tmp_path / "missing.csv")


def test_duplicate_header(tmp_path: Path) -> None:
    _bad(tmp_path, ["time_s,roll_rad,roll_rad,motor_torque_Nm"] + [f"{k},0,0,0" for k in range(30)], "twice")
