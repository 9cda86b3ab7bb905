"""The four real PX4 logs as they come: a chosen span or one line naming the log and the reason in plant terms."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest

from cwstab.ulog import load_ulog, summarize, torque_scale_hint

DATA = Path(__file__).resolve().parent / "data" / "px4"
SMALL = DATA / "sample_log_small.ulg"  # real hardware, armed 0-5.52 s, a 164 ms torque-topic gap at 0.018 s
EVENTS = DATA / "sample_px4_events.ulg"  # PX4 SITL, armed 14.9-30.1 s, vehicle_torque_setpoint, CA_ROTOR* params
LOGS = sorted(DATA.glob("*.ulg"))
DURATION = re.compile(r"(\d+(?:\.\d+)?(?:e[+-]?\d+)?) s\b")


def _run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    from cwstab.cli import main

    with pytest.raises(SystemExit) as info:
        main(args)
    cap = capsys.readouterr()
    return int(info.value.code or 0), cap.out, cap.err


def _one_line_reason(path: Path, err: str) -> str:
    assert err.count("\n") == 1, err
    assert err.startswith(f"cwstab: error: {path}: ")
    assert "Traceback" not in err
    assert all(float(x) <= 1e4 for x in DURATION.findall(err)), err  # no "record 5e10 s"
    return err


def test_the_four_logs_are_here() -> None:
    assert [p.name for p in LOGS] == [
        "sample.ulg",
        "sample_log_small.ulg",
        "sample_logging_tagged_and_default_params.ulg",
        "sample_px4_events.ulg",
    ]


@pytest.mark.parametrize("path", LOGS, ids=lambda p: p.stem)
def test_convert_chooses_and_states_the_longest_usable_span(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "log.csv"
    code, text, err = _run(["convert", str(path), "--out", str(out)], capsys)
    assert code == 0, err
    m = re.search(r"span (\d+\.\d+)–(\d+\.\d+) s chosen .*the longest of \d+ usable spans", text)
    assert m, text
    lo, hi = float(m[1]), float(m[2])
    assert "normalised command" in text  # no --torque-scale: said, not pretended N·m
    rows = out.read_text(encoding="utf-8").splitlines()
    assert rows[0] == "time_s,roll_rad,motor_command_norm,armed"  # not labelled N·m
    assert "--columns motor=motor_command_norm" in text
    t = [float(r.split(",")[0]) for r in rows[1:]]
    assert t[0] == pytest.approx(lo, abs=1e-3)
    assert t[-1] <= hi + 1e-6
    lg = load_ulog(path, require_armed=False, t_from=lo, t_to=hi)  # the chosen span is itself gap-free
    assert lg.n == len(t)
    s = summarize(path)
    if s.armed_spans:  # inside one armed span
        assert any(a - 1e-3 <= lo and hi <= b + 1e-3 for a, b in s.armed_spans)
    if path == SMALL:  # the span around the 164 ms gap, up to the disarm
        assert (lo, hi) == pytest.approx((0.182, 5.521), abs=2e-3)
        assert "gap of 164 ms at 0.018 s" in text
    if path == EVENTS:
        assert (lo, hi) == pytest.approx((14.936, 30.140), abs=2e-3)


@pytest.mark.parametrize("path", LOGS, ids=lambda p: p.stem)
def test_identify_fits_or_names_the_reason_in_plant_terms(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "model.toml"
    code, text, err = _run(["identify", str(path), "--out", str(out)], capsys)
    if code == 0:
        doc = tomllib.loads(out.read_text(encoding="utf-8"))
        assert "chosen" in doc["source"]["logs"][0]["span_choice"]
        assert "chosen" in text
        assert "u·s²/rad" in text  # normalised units, stated
        if path == SMALL:  # a hover roll under PX4's rate loop: θ' ∝ command, J/B below a sample
            assert "J is not resolved by the data" in " ".join(err.split())
    else:
        assert code == 2
        _one_line_reason(path, err)
        assert not out.exists()


def test_a_degenerate_fit_says_the_roll_does_not_respond() -> None:
    """A slowest mode of 2e6 s on a 5.3 s log (main at 600f24a asked to "record at least 2.24e+11 s")."""
    from cwstab.errors import IdentificationError
    from cwstab.identify import checks

    lg = load_ulog(SMALL, torque_scale=50.0, t_from=0.2, t_to=5.5)
    with pytest.raises(IdentificationError) as info:  # J 1, K 1e-10, B 1e-6: under-damped, 2/b = 2e6 s
        checks.check_duration([lg], 1e-10, 1.0, 1e-6, 0.3, allow_short=True)  # not "short": refused anyway
    msg = str(info.value)
    assert msg.startswith(f"{SMALL}: the roll does not respond to the torque within the log (5.3 s at 403.9 Hz)")
    assert all(float(x) <= 1e4 for x in DURATION.findall(msg)), msg
    assert "record" not in msg
    assert checks.check_duration([lg], 0.25, 1.0, 1.0, 0.3) is None  # a 2 s mode: 4.3 s < 5.3 s, long enough
    with pytest.raises(IdentificationError, match=r"too short .* 24\s? s time constant .* record at least 48\.2 s"):
        checks.check_duration([lg], 0.04, 1.0, 1.0, 0.3)  # a 24 s mode (within 10 log lengths): a real request


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--from", "0", "--to", "3"], "gap of 164 ms at 0.018 s inside"),  # explicit span with a gap: an error
        (["--from", "5.7", "--to", "6.4"], "disarmed throughout 5.7–6.4 s"),  # no armed part
        (["--torque-scale", "0"], "--torque-scale: expected a finite number > 0"),
        (["--torque-scale", "-3"], "--torque-scale: expected a finite number > 0"),
        (["--torque-scale", "nan"], "--torque-scale: expected a finite number > 0"),
        (["--torque-scale", "inf"], "--torque-scale: expected a finite number > 0"),
    ],
)
@pytest.mark.parametrize("command", ["convert", "identify"])
def test_bad_spans_and_scales_are_one_line_and_write_nothing(
    command: str, extra: list[str], match: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / ("log.csv" if command == "convert" else "model.toml")
    code, _, err = _run([command, str(SMALL), "--out", str(out), *extra], capsys)
    assert code == 2
    assert match in _one_line_reason(SMALL, err)
    assert list(tmp_path.iterdir()) == []


def test_torque_scale_hint_from_logged_rotor_parameters() -> None:
    p = summarize(EVENTS).parameters
    hint = torque_scale_hint(p)
    side = sum(p[f"CA_ROTOR{i}_CT"] * p[f"CA_ROTOR{i}_PY"] for i in range(4) if p[f"CA_ROTOR{i}_PY"] > 0)
    assert math.isfinite(side)
    assert side > 0
    assert f"--torque-scale {side:.3g}" in hint
    assert torque_scale_hint(summarize(SMALL).parameters) == ""  # older PX4: no CA_ROTOR* logged
