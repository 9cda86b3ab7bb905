"""``[sensors]``: the IMU channels as data — config, simulation, simulate-log and the log readers (issue 21 item 1)."""

from __future__ import annotations

import dataclasses
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_helpers import run_cli

from cwstab.config import Settings, load_settings, settings_from_mapping
from cwstab.config.sensors import channel_names, resolved_imus
from cwstab.controllers.base import Controller
from cwstab.controllers.factory import build_controllers
from cwstab.errors import ConfigError, LogError
from cwstab.logs import check_sensor_columns, load_log
from cwstab.model import RollModel
from cwstab.sensors import SensorSuite, hermite
from cwstab.simlog import SimLogSettings, simulate_log, write_log
from cwstab.simulate.batch import PlantBatch, batch_sensor, run_batch
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import Scenario, builtin_scenarios

GYRO = {"channels": ["angle", "rate"], "rate_hz": 100.0, "rate_sigma_deg_s": 0.2}


def _settings(*imus: dict[str, Any]) -> Settings:
    return settings_from_mapping({"sensors": {"imu": list(imus)}})


@cache
def _pid() -> Controller:
    return build_controllers(RollModel(), Settings(), ["pid"])["pid"]


def _short(name: str = "step_15lb", duration: float = 20.0) -> Scenario:
    return dataclasses.replace(builtin_scenarios()[name], duration_s=duration)


def _run(settings: Settings, scenario: Scenario | None = None) -> SimResult:
    c = _pid()
    return simulate(c, make_plant(RollModel(), settings, c.Ts), scenario or _short(), settings)


def test_default_is_todays_single_angle_imu() -> None:
    s = Settings()
    assert s.sensors.is_default
    assert "sensors" not in s.to_dict()
    (m,) = resolved_imus(s.sensors, s.mpc.Ts, s.noise.imu_sigma_deg)
    assert m.channels == ("angle",)
    assert m.ratio == 1
    assert m.rate_hz == pytest.approx(10.0)
    assert m.angle_sigma == pytest.approx(np.deg2rad(0.1), rel=1e-15)
    assert channel_names(s.sensors) == ("imu0.angle",)
    assert load_settings(None).digest() == Settings().digest()


def test_defaults_reproduce_todays_run_exactly() -> None:
    """The default, an explicit equal [sensors] table, and the channel path (forced) give the same run bit for bit."""
    base = _run(Settings())
    assert np.array_equal(base.sensors["imu0.angle"].value, base.theta_meas)
    same = _run(_settings({"channels": ["angle"]}))
    assert np.array_equal(same.tau_cmd, base.tau_cmd)
    assert np.array_equal(same.theta_meas, base.theta_meas)
    # a rate channel added: the angle stream and every controller input unchanged (its own RNG stream)
    gyro = _run(_settings({"channels": ["angle", "rate"]}))
    assert np.array_equal(gyro.theta_meas, base.theta_meas)
    assert np.array_equal(gyro.tau_cmd, base.tau_cmd)
    assert np.array_equal(gyro.sensors["imu0.angle"].value, base.theta_meas)
    # a second IMU: the controllers still read imu0's angle
    two = _run(_settings({"channels": ["angle"]}, {"channels": ["angle", "rate"], "angle_sigma_deg": 0.3}))
    assert np.array_equal(two.tau_cmd, base.tau_cmd)
    assert set(two.sensors) == {"imu0.angle", "imu1.angle", "imu1.rate"}
    assert not np.array_equal(two.sensors["imu1.angle"].value, base.theta_meas)


def test_fast_imu_channels_are_time_stamped_and_exact_at_control_samples() -> None:
    r = _run(_settings(GYRO))
    a, g = r.sensors["imu0.angle"], r.sensors["imu0.rate"]
    n = r.t.size
    assert a.t.size == g.t.size == 10 * (n - 1) + 1
    assert a.unit == "rad"
    assert g.unit == "rad/s"
    np.testing.assert_allclose(a.t[::10], r.t, rtol=0, atol=1e-12)
    assert np.array_equal(a.value[::10], r.theta_meas)  # the controllers read the angle at the control samples
    # the noise-free angle channel is the true motion (Hermite between samples, exact at them)
    clean = _settings({**GYRO, "angle_sigma_deg": 1e-12, "rate_sigma_deg_s": 1e-12})
    rc = _run(clean)
    np.testing.assert_allclose(rc.sensors["imu0.angle"].value[::10], rc.theta, atol=1e-13)
    # the rate channel follows the finite difference of the true angle
    th = rc.sensors["imu0.angle"].value
    mid = np.diff(th) / np.diff(rc.sensors["imu0.angle"].t)
    rate = rc.sensors["imu0.rate"].value
    scale = float(np.max(np.abs(rate)))
    assert scale > 1e-3
    np.testing.assert_allclose(0.5 * (rate[1:] + rate[:-1]), mid, atol=2e-3 * scale)


def test_gyro_channel_has_the_configured_sigma_bias_and_random_walk() -> None:
    """Statistically, fixed seeds: the rate channel's error is white σ + constant bias + random walk."""
    Ts, n = 0.1, 2001
    walk = 0.02  # (deg/s)/√s
    s = _settings({"channels": ["angle", "rate"], "rate_hz": 100.0, "rate_sigma_deg_s": 0.3, "rate_bias_deg_s": 1.5})
    (m,) = resolved_imus(s.sensors, Ts, 0.1)
    zero = np.zeros(n)
    err = SensorSuite((m,), 3, Ts, n).channels(zero, zero)["imu0.rate"].value
    assert np.rad2deg(np.mean(err)) == pytest.approx(1.5, abs=3 * 0.3 / np.sqrt(err.size))
    assert np.rad2deg(np.std(err)) == pytest.approx(0.3, rel=0.02)
    sw = _settings({**GYRO, "rate_sigma_deg_s": 1e-6, "rate_bias_walk_deg_s_sqrt_s": walk})
    (mw,) = resolved_imus(sw.sensors, Ts, 0.1)
    incs = []
    for seed in range(4):
        b = np.rad2deg(SensorSuite((mw,), seed, Ts, n).channels(zero, zero)["imu0.rate"].value)
        incs.append(np.diff(b))
    dt = Ts / 10
    assert np.std(np.concatenate(incs)) == pytest.approx(walk * np.sqrt(dt), rel=0.02)
    # quantisation, and a latency of one control sample: the controllers read θ one sample late
    r = _run(_settings({**GYRO, "angle_quant_deg": 0.05}))
    q = np.deg2rad(0.05)
    v = r.sensors["imu0.angle"].value
    assert np.array_equal(v, q * np.round(v / q))
    assert np.unique(v).size > 5
    late = _run(_settings({**GYRO, "angle_sigma_deg": 1e-12, "latency_s": 0.1}))
    assert late.theta_meas[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(late.theta_meas[1:], late.theta[:-1], atol=1e-12)
    assert np.max(np.abs(late.theta)) > 1e-3
    x = np.array([-0.5, 0.0, 2.0])
    th, om = hermite(x, 0.1, np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.6, 0.7]))
    assert list(th) == [0.0, 1.0, 3.0]
    assert list(om) == [0.0, 0.5, 0.7]


@pytest.mark.parametrize(
    ("imu", "key", "what"),
    [
        ({"rate_hz": 15.0}, "sensors.imu[0].rate_hz", "integer multiple of the control rate 10 Hz"),
        ({"rate_hz": 5.0}, "sensors.imu[0].rate_hz", "integer multiple"),
        ({"channels": ["rate"], "rate_sigma_deg_s": 0.0}, "sensors.imu[0].rate_sigma_deg_s", "expected > 0"),
        ({"rate_sigma_deg_s": -0.1}, "sensors.imu[0].rate_sigma_deg_s", "expected > 0"),
        ({"rate_sigma_deg_s": float("nan")}, "sensors.imu[0].rate_sigma_deg_s", "finite"),
        ({"angle_sigma_deg": 0.0}, "sensors.imu[0].angle_sigma_deg", "expected > 0"),
        ({"angle_sigma_deg": float("inf")}, "sensors.imu[0].angle_sigma_deg", "finite"),
        ({"channels": ["gps"]}, "sensors.imu[0].channels[0]", "expected one of"),
        ({"channels": []}, "sensors.imu[0].channels", "non-empty"),
        ({"latency_s": -1.0}, "sensors.imu[0].latency_s", ">= 0"),
        ({"sigma": 1.0}, "sensors.imu[0].sigma", "unknown setting"),
    ],
)
def test_bad_sensor_settings_are_one_line_errors(imu: dict[str, Any], key: str, what: str) -> None:
    with pytest.raises(ConfigError) as exc:
        _settings(imu)
    msg = str(exc.value)
    assert msg.startswith(key + ":")
    assert what in msg
    assert "\n" not in msg


def test_bad_sensor_tables() -> None:
    for doc, key in (
        ({"sensors": {"imu": []}}, "sensors.imu"),
        ({"sensors": {"imus": []}}, "sensors.imus"),
        ({"sensors": {"imu": [{}, {}, {}]}}, "sensors.imu"),
        ({"sensors": {"imu": [{"channels": ["rate"]}]}}, "sensors.imu"),
    ):
        with pytest.raises(ConfigError, match=f"^{key}:"):
            settings_from_mapping(doc)


def test_batched_engine_reads_the_configured_angle_like_the_single_run() -> None:
    """run_batch (sweep, tune) with a fast, late, quantised imu0 angle equals the single runs row by row."""
    assert batch_sensor(Settings(), 0.1) == (np.deg2rad(0.1), None)
    plain = batch_sensor(_settings({"channels": ["angle", "rate"], "angle_sigma_deg": 0.2}), 0.1)
    assert plain == (np.deg2rad(0.2), None)
    model = RollModel.nominal()
    plants = PlantBatch(np.full(3, model.J) * [1.0, 1.2, 0.9], np.full(3, model.K), np.full(3, model.B), np.ones(3))
    seeds = np.array([4, 5, 6])
    for imus in (
        [{**GYRO, "angle_quant_deg": 0.02, "latency_s": 0.03}],
        [{"channels": ["rate"]}, {"channels": ["angle"], "angle_sigma_deg": 0.2}],  # the controllers read imu1
    ):
        s = _settings(*imus)
        assert batch_sensor(s, 0.1)[1] is not None
        sc = _short(duration=20.0)
        br = run_batch("mpc_unconstrained", model, s, plants, sc, seeds, full=True)
        for i in range(plants.n):
            si = dataclasses.replace(s, noise=dataclasses.replace(s.noise, seed=int(seeds[i])))
            c = build_controllers(model, si, ["mpc_unconstrained"])["mpc_unconstrained"]
            one = simulate(c, make_plant(plants.model(i), si, c.Ts), sc, si)
            np.testing.assert_allclose(
                br.theta_meas[:, i], one.theta_meas, rtol=0, atol=1e-12
            )  # plants agree to ~1e-15
            np.testing.assert_allclose(br.tau_cmd[:, i], one.tau_cmd, rtol=0, atol=1e-9 * 800)


def _two_imus() -> Settings:
    return _settings(
        {"channels": ["angle", "rate"], "rate_sigma_deg_s": 0.2, "rate_bias_deg_s": 0.5},
        {"channels": ["angle", "rate"], "angle_sigma_deg": 0.15},
    )


def test_simulate_log_round_trip_through_the_reader(tmp_path: Path) -> None:
    s = _two_imus()
    sl = SimLogSettings(kind="steps", duration_s=30.0, rate_hz=50.0, seed=2)
    log = simulate_log(RollModel(), sl, sensors=s.sensors, imu_sigma_deg=0.1)
    assert set(log.sensors) == {"imu0.angle", "imu0.rate", "imu1.angle", "imu1.rate"}
    path = tmp_path / "two.csv"
    write_log(log, path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["time_s", "roll_deg", "motor_torque_Nm", "disturbance_torque_Nm"]
    assert header[4:] == ["imu0_roll_rad", "imu0_rate_rad_s", "imu1_roll_rad", "imu1_rate_rad_s"]
    back = load_log(path)
    check_sensor_columns(back, s.sensors)
    for c, v in log.sensors.items():
        np.testing.assert_allclose(back.sensors[c], v, rtol=1e-8, atol=1e-12)
    # the channels carry their configured errors: imu0's rate bias, imu1's angle σ
    th_true = simulate_log(RollModel(), dataclasses.replace(sl, noise_deg=0.0)).theta
    err1 = back.sensors["imu1.angle"] - th_true
    assert np.rad2deg(np.std(err1)) == pytest.approx(0.15, rel=0.1)
    assert np.rad2deg(np.mean(back.sensors["imu0.rate"] - np.gradient(th_true, log.Ts))) == pytest.approx(0.5, abs=0.05)
    # the default writes today's four columns and nothing else
    plain = simulate_log(RollModel(), sl, sensors=Settings().sensors)
    assert plain.sensors == {}
    write_log(plain, tmp_path / "plain.csv")
    assert (tmp_path / "plain.csv").read_text().splitlines()[0].count(",") == 3


def test_missing_channel_and_two_imus_with_one_column(tmp_path: Path) -> None:
    one = _settings({"channels": ["angle", "rate"]})
    log = simulate_log(RollModel(), SimLogSettings(duration_s=10.0), sensors=one.sensors)
    path = tmp_path / "one.csv"
    write_log(log, path)
    back = load_log(path)
    check_sensor_columns(back, one.sensors)
    check_sensor_columns(back, Settings().sensors)
    with pytest.raises(LogError) as exc:
        check_sensor_columns(back, _two_imus().sensors)
    msg = str(exc.value)
    assert "declares two IMUs" in msg
    assert "imu1_rate_rad_s" in msg
    assert "\n" not in msg
    text = path.read_text().splitlines()
    cols = text[0].split(",")
    drop = cols.index("imu0_rate_rad_s")
    (tmp_path / "no_rate.csv").write_text(
        "\n".join(",".join(c for i, c in enumerate(r.split(",")) if i != drop) for r in text) + "\n"
    )
    with pytest.raises(LogError, match=r"no column 'imu0_rate_rad_s' or 'imu0_rate_deg_s' for the configured"):
        check_sensor_columns(load_log(tmp_path / "no_rate.csv"), one.sensors)


def test_cli_simulate_log_writes_channels_and_refuses_bad_sensors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "sensors.toml"
    cfg.write_text('[[sensors.imu]]\nchannels = ["angle", "rate"]\nrate_sigma_deg_s = 0.2\n')
    out = tmp_path / "log.csv"
    code, _, err = run_cli(["simulate-log", str(out), "--duration", "10", "--config", str(cfg)], capsys)
    assert code == 0, err
    assert load_log(out).sensors.keys() == {"imu0.angle", "imu0.rate"}
    bad = tmp_path / "bad.toml"
    bad.write_text("[[sensors.imu]]\nrate_hz = 25.0\n")
    out2 = tmp_path / "never.csv"
    code, _, err = run_cli(["simulate-log", str(out2), "--duration", "10", "--config", str(bad)], capsys)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert "sensors.imu[0].rate_hz" in lines[0]
    assert lines[0].startswith("cwstab: error:")
    assert not out2.exists()
    bad.write_text('[[sensors.imu]]\nchannels = ["rate"]\nrate_sigma_deg_s = nan\n')
    code, _, err = run_cli(["simulate-log", str(out2), "--config", str(bad)], capsys)
    assert code == 2
    assert "sensors.imu[0].rate_sigma_deg_s" in err
    assert not out2.exists()


def test_ulog_import_reads_the_gyro() -> None:
    from cwstab.ulog import load_ulog

    data = Path(__file__).parent / "data" / "px4"
    log = load_ulog(data / "sample_px4_events.ulg")
    assert set(log.sensors) == {"imu0.angle", "imu0.rate"}
    assert log.sensors["imu0.rate"].shape == log.t.shape
    assert np.all(np.isfinite(log.sensors["imu0.rate"]))
    assert np.array_equal(log.sensors["imu0.angle"], log.theta)
    check_sensor_columns(log, _settings({"channels": ["angle", "rate"]}).sensors)
    with pytest.raises(LogError, match="declares two IMUs"):
        check_sensor_columns(log, _two_imus().sensors)


def test_cli_identify_refuses_a_log_without_a_configured_channel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "plain.csv"
    write_log(simulate_log(RollModel(), SimLogSettings(duration_s=20.0)), log)
    cfg = tmp_path / "gyro.toml"
    cfg.write_text('[[sensors.imu]]\nchannels = ["angle", "rate"]\n')
    out = tmp_path / "model.toml"
    code, _, err = run_cli(["identify", str(log), "--config", str(cfg), "--out", str(out)], capsys)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error:")
    assert "'imu0_rate_rad_s'" in lines[0]
    assert not out.exists()


def test_ulog_import_reads_two_gyro_instances_as_two_imus(tmp_path: Path) -> None:
    """A flight log written with pyulog's writer: sensor_gyro instances 0 and 1 at 200 Hz → imu0.rate, imu1.rate."""
    from pyulog import ULog

    from cwstab.ulog import load_ulog

    small = Path(__file__).parent / "data" / "px4" / "sample_log_small.ulg"
    ulog = ULog(str(small), message_name_filter_list=["vehicle_attitude", "actuator_controls_0", "sensor_gyro"])
    for lst in (ulog.logged_messages, ulog.dropouts, ulog.changed_parameters):
        lst.clear()
    ulog.logged_messages_tagged.clear()
    t50, t100, t200 = (np.arange(int(30 * f) + 1) / f for f in (50.0, 100.0, 200.0))
    rate_true = 0.05 * np.sin(2 * np.pi * 0.3 * t200)
    theta = 0.05 / (2 * np.pi * 0.3) * (1 - np.cos(2 * np.pi * 0.3 * t100))
    signals = {
        ("vehicle_attitude", 0): (t100, {"q[0]": np.cos(theta / 2), "q[1]": np.sin(theta / 2)}),
        ("actuator_controls_0", 0): (t50, {"control[0]": 0.1 * np.sign(np.sin(t50))}),
        ("sensor_gyro", 0): (t200, {"x": rate_true + 0.001}),
        ("sensor_gyro", 1): (t200, {"x": rate_true - 0.002}),
        ("sensor_gyro", 2): (t200, {"x": rate_true + 0.5}),  # a third instance: not an IMU of cwstab's
    }
    t0 = int(ulog.start_timestamp) + 1_000_000
    for d in ulog.data_list:
        t, values = signals[(d.name, d.multi_id)]
        new = {k: np.zeros(t.size, dtype=v.dtype) for k, v in d.data.items()}
        new["timestamp"] = (t0 + np.round(t * 1e6)).astype(d.data["timestamp"].dtype)
        for k, v in values.items():
            new[k] = np.asarray(v, dtype=d.data[k].dtype)
        d.data = new
    path = tmp_path / "two_gyros.ulg"
    ulog.write_ulog(str(path))
    log = load_ulog(path, t_from=2.0, t_to=28.0, require_armed=False)
    assert set(log.sensors) == {"imu0.angle", "imu0.rate", "imu1.rate"}
    want = 0.05 * np.sin(2 * np.pi * 0.3 * (log.t - 1.0))  # the signals start 1 s after the log
    np.testing.assert_allclose(log.sensors["imu0.rate"] - 0.001, want, atol=1e-4)  # linear interpolation at 200 Hz
    np.testing.assert_allclose(log.sensors["imu1.rate"] + 0.002, want, atol=1e-4)
    check_sensor_columns(log, _settings({"channels": ["angle", "rate"]}, {"channels": ["rate"]}).sensors)


def test_motor_plant_measures_the_gyro_too() -> None:
    s = _settings({"channels": ["angle", "rate"], "angle_sigma_deg": 1e-9, "rate_sigma_deg_s": 1e-9})
    s = dataclasses.replace(s, sim=dataclasses.replace(s.sim, plant="motors"))
    r = _run(s, _short(duration=20.0))
    assert r.plant == "motors"
    rate = r.sensors["imu0.rate"].value
    np.testing.assert_allclose(r.sensors["imu0.angle"].value, r.theta, atol=1e-9)
    slope = np.gradient(r.theta, r.Ts)
    assert np.max(np.abs(rate)) > 1e-3
    assert np.max(np.abs(rate[2:-2] - slope[2:-2])) < 0.1 * np.max(np.abs(rate))  # central difference at Ts
