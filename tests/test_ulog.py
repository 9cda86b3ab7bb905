"""PX4 ULog import: real PX4 files parse and get specific answers; a simulated ULog round trip recovers the model."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from cwstab.errors import CwstabError, IdentificationError, LogError
from cwstab.identify import IdentSettings, identify, identify_files
from cwstab.logs import RollLog, load_log
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, make_inputs, simulate_roll
from cwstab.steps.identify import identify_step
from cwstab.ulog import UlogOptions, load_ulog, quaternion_roll, summarize

DATA = Path(__file__).resolve().parent / "data" / "px4"
SMALL = DATA / "sample_log_small.ulg"  # real hardware, armed ~0-5.5 s, one dropout
DISARMED = DATA / "sample_logging_tagged_and_default_params.ulg"  # PX4 SITL, disarmed throughout
NOMINAL = RollModel(6374.5, 25489.0, 3000.0, 1.0)


def test_real_hardware_log_parses_topics_rates_armed_spans_dropouts() -> None:
    s = summarize(SMALL)
    att, ctl = s.topic("vehicle_attitude"), s.topic("actuator_controls_0")
    assert att is not None
    assert ctl is not None
    assert att.rate_hz == pytest.approx(200.0, rel=0.05)
    assert ctl.rate_hz > att.rate_hz  # topics at different rates
    assert s.armed_source == "vehicle_status.arming_state"
    assert len(s.armed_spans) == 1
    a, b = s.armed_spans[0]
    assert a == pytest.approx(0.0, abs=0.1)
    assert b == pytest.approx(5.52, abs=0.05)
    assert len(s.dropouts) == 1
    assert s.dropouts[0][1] == pytest.approx(0.030)
    assert s.hardware["ver_hw"] == "CUBEPILOT_CUBEORANGE"
    assert len(s.parameters) == 980
    assert "[commander] Takeoff detected" in s.messages


def test_real_log_roll_from_quaternion_aligned_on_the_controller_clock() -> None:
    lg = load_ulog(SMALL, torque_scale=50.0, t_from=0.5, t_to=5.0)
    assert lg.Ts == pytest.approx(1 / 400.0, rel=0.05)  # the grid: the torque topic median step (~400 Hz)
    assert np.all(np.abs(np.diff(lg.t) - lg.Ts) < 1e-9)
    assert np.max(np.abs(lg.theta)) < np.deg2rad(3.0)  # hover: roll within a few degrees
    assert lg.source["hw_ver_hw"] == "CUBEPILOT_CUBEORANGE"
    assert lg.source["torque_signal"] == "actuator_controls_0.control[0]"
    assert lg.armed is not None
    assert lg.armed.all()


def test_real_flight_spans_get_specific_answers() -> None:
    with pytest.raises(LogError, match=r"disarmed at .* choose --from/--to inside an armed span: 0\.000–5\.5"):
        load_ulog(SMALL, torque_scale=50.0, t_from=1.0)  # an explicit span wins, and must be armed
    with pytest.raises(LogError, match=r"disarmed throughout .* no motor excitation"):
        identify_files([DISARMED], ulog=UlogOptions(torque_scale=10.0))
    with pytest.raises(LogError, match="--torque-scale"):
        load_ulog(SMALL, torque_scale=-1.0)
    # a multirotor's roll: integrating, closed loop; refused, or K flagged, with the pointer to inverse dynamics
    try:
        res = identify_files([SMALL], ulog=UlogOptions(torque_scale=50.0, t_from=0.2, t_to=5.5))
        said = res.identifiability["K"]
    except IdentificationError as exc:
        said = str(exc)
    assert "integrating" in said or "too short" in said or "does not respond" in said, said
    assert "inverse-dynamics" in said, said


def test_bad_selections_and_files_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="topic 'nope'"):
        load_ulog(SMALL, roll="nope", torque_scale=1.0)
    with pytest.raises(LogError, match="no field 'control\\[99\\]'"):
        load_ulog(SMALL, torque="actuator_controls_0.control[99]", torque_scale=1.0)
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"ULog\x01\x12\x35" + b"\x00" * 40)
    with pytest.raises(LogError, match=r"not a valid PX4 ULog|cannot read"):
        load_ulog(bad, torque_scale=1.0)


def test_convert_writes_a_csv_that_identify_reads(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cwstab.cli import main

    out = tmp_path / "small.csv"
    with pytest.raises(SystemExit) as info:
        main(["convert", str(SMALL), "--out", str(out), "--torque-scale", "50", "--from", "0.5", "--to", "5"])
    assert not info.value.code
    text = capsys.readouterr().out
    assert "armed (vehicle_status.arming_state): 0.000–5.521 s" in text
    assert "logging dropouts: 1174.058 s (30 ms)" in text
    lg = load_log(out)
    assert lg.n > 1000
    assert out.read_text(encoding="utf-8").splitlines()[0] == "time_s,roll_rad,motor_torque_Nm,armed"


def test_quaternion_roll_matches_euler() -> None:
    phi = np.linspace(-1.5, 1.5, 7)
    q = (np.cos(phi / 2), np.sin(phi / 2), np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(quaternion_roll(*q), phi, atol=1e-12)


def _write_simulated_ulog(path: Path, model: RollModel, scale: float, seed: int) -> RollLog:
    """A simulated roll test written with pyulog's writer in a real file's formats (attitude 100 Hz, torque 50 Hz)."""
    from pyulog import ULog

    keep = ["vehicle_attitude", "actuator_controls_0", "vehicle_status"]
    ulog = ULog(str(SMALL), message_name_filter_list=keep)
    for lst in (ulog.logged_messages, ulog.dropouts, ulog.changed_parameters):
        lst.clear()
    ulog.logged_messages_tagged.clear()
    s = SimLogSettings(kind="steps", duration_s=120.0, motor_Nm=400.0, seed=seed)
    t50 = np.arange(6001) * 0.02
    tau50, _ = make_inputs(s, t50, 5.5)
    tau100 = np.repeat(tau50, 2)[:-1]
    t100 = np.arange(tau100.size) * 0.01
    rng = np.random.default_rng(seed)
    theta = simulate_roll(model, 0.01, tau100, np.zeros(tau100.size)) + np.deg2rad(0.1) * rng.standard_normal(t100.size)
    t0 = int(ulog.start_timestamp) + 1_000_000
    signals = {
        "vehicle_attitude": (t100, {"q[0]": np.cos(theta / 2), "q[1]": np.sin(theta / 2)}),
        "actuator_controls_0": (t50, {"control[0]": tau50 / scale}),
        "vehicle_status": (np.arange(0.0, 121.0, 0.5), {"arming_state": 2}),
    }
    for d in ulog.data_list:
        t, values = signals[d.name]
        n = t.size
        new = {k: np.zeros(n, dtype=v.dtype) for k, v in d.data.items()}
        new["timestamp"] = (t0 + np.round(t * 1e6)).astype(d.data["timestamp"].dtype)
        for k, v in values.items():
            new[k] = np.asarray(np.broadcast_to(v, (n,)), dtype=d.data[k].dtype)
        d.data = new
    ulog.write_ulog(str(path))
    return RollLog("direct.csv", t50, theta[::2], tau50, np.zeros(t50.size), 0.02)  # what the CSV path would read


def test_simulated_ulog_round_trip_recovers_the_model(tmp_path: Path) -> None:
    path = tmp_path / "sim_flight.ulg"
    direct = _write_simulated_ulog(path, NOMINAL, scale=400.0, seed=12)
    s = summarize(path)
    assert s.topic("vehicle_attitude") is not None
    lg = load_ulog(path, torque_scale=400.0, t_from=1.0)
    assert lg.Ts == pytest.approx(0.02, rel=1e-6)
    res = identify([lg], IdentSettings())
    m = res.model
    for name in ("J", "K", "B"):
        assert getattr(m, name) == pytest.approx(getattr(NOMINAL, name), rel=0.02), name
    assert m.Td is not None
    assert abs(m.Td - 1.0) < 0.010  # a one-sample (20 ms) misalignment of the two topics would fail here
    ref = identify([direct]).model  # the CSV path on the same samples: the ULog path adds no error
    assert ref.Td is not None
    for name in ("J", "K", "B"):
        assert getattr(m, name) == pytest.approx(getattr(ref, name), rel=1e-3), name
    assert abs(m.Td - ref.Td) < 1e-3
    assert res.sources[str(path)]["format"] == "PX4 ULog"


def test_ulog_identify_writes_source_with_parameters_and_hardware(tmp_path: Path) -> None:
    import tomllib

    path = tmp_path / "sim_flight.ulg"
    _write_simulated_ulog(path, NOMINAL, scale=400.0, seed=12)
    out = tmp_path / "model.toml"
    identify_step([path], ulog=UlogOptions(torque_scale=400.0, t_from=1.0), out=out)
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    src = doc["source"]["logs"][0]
    assert src["hw_ver_hw"] == "CUBEPILOT_CUBEORANGE"
    assert src["roll_signal"] == "vehicle_attitude.q → roll"
    assert src["parameter_count"] == 980
    assert len(src["parameters"]) == 980
    assert src["armed_spans_s"]
    assert src["torque_unit"] == "N·m"
    assert src["span_choice"].startswith("--from/--to: 1.000–")


def test_without_torque_scale_the_model_is_in_normalised_units(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import tomllib

    from cwstab.cli import main
    from cwstab.ulog import NORMALISED, NORMALISED_UNITS

    path = tmp_path / "sim_flight.ulg"
    _write_simulated_ulog(path, NOMINAL, scale=400.0, seed=12)
    out = tmp_path / "model.toml"
    with pytest.raises(SystemExit) as info:  # no scale, no span: the default path
        main(["identify", str(path), "--out", str(out)])
    assert not info.value.code
    cap = capsys.readouterr()
    assert re.search(r": span \d+\.\d+–\d+\.\d+ s chosen .*longest of 1 usable spans \(armed", cap.out)
    assert "u·s²/rad" in cap.out  # the summary table's units
    assert "kg·m²" not in cap.out
    assert "normalised command" in cap.err  # and a warning
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    for name in ("J", "K", "B"):  # per unit of the normalised command: the N·m model divided by the scale
        assert doc["model"][name] == pytest.approx(getattr(NOMINAL, name) / 400.0, rel=0.03), name
    src = doc["source"]["logs"][0]
    assert src["torque_unit"] == NORMALISED
    assert src["parameter_units"] == NORMALISED_UNITS
    assert "torque_scale_Nm" not in src
    assert "chosen" in src["span_choice"]
    assert any("normalised command" in n and "not N·m" in n for n in doc["identifiability"]["notes"])
    assert "not SI (J u·s²/rad, K u/rad, B u·s/rad" in out.read_text(encoding="utf-8").splitlines()[0]


def test_cli_identify_ulog_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    from cwstab.cli import main

    with pytest.raises(SystemExit) as info:
        main(["identify", str(DISARMED), "--torque-scale", "10"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "no motor excitation" in err
    assert issubclass(LogError, CwstabError)


def test_damaged_ulog_files_give_one_line_errors(tmp_path: Path) -> None:
    raw = SMALL.read_bytes()
    rng = np.random.default_rng(1)
    for i in range(12):
        data = bytearray(raw[: int(rng.integers(0, len(raw)))] if i % 2 else raw)
        for _ in range(50 * (i % 3 == 0)):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        p = tmp_path / f"damaged_{i}.ulg"
        p.write_bytes(bytes(data))
        msg = ""
        try:
            load_ulog(p, torque_scale=10.0, t_from=0.5, t_to=5.0)
        except CwstabError as exc:  # anything else (ValueError from a damaged message, ...) fails the test
            msg = str(exc)
        assert "\n" not in msg
