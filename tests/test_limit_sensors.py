"""The causal limit per sensor set (cwstab.limit.lifting, multichannel, sensorsets; ``limit --sensor-sets``).

The lifted channels' responses against independent integrations, the default set against today's SOCP, the
multi-channel SOCP's own predictions replayed on the plant, the gyro's zero DC gain, and the bad inputs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from cli_helpers import run_cli

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.errors import ConfigError
from cwstab.limit import causal_limit
from cwstab.limit.causal import DEFAULT_FAST_TAPS, responses
from cwstab.limit.lifting import Channel, ExactSampler, channel_samples
from cwstab.limit.multichannel import MultiChannel, TapLayout
from cwstab.limit.sensorsets import BASE, gyro_sigma, named_sets, parse_set, sensor_set_limits
from cwstab.model import RollModel
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import scenario_from_mapping

SETTINGS = Settings()
NOMINAL = RollModel.nominal()
SIGMA = math.radians(SETTINGS.noise.imu_sigma_deg)
GYRO = math.radians(0.0099)
# short runs keep the SOCPs small: 15 lb from t = 2 s (16 s), a 1 − cos gust over 4 s from t = 2 s (20 s)
STEP = scenario_from_mapping(
    "short_step", {"kind": "weight_steps", "duration_s": 16.0, "times_s": [2.0], "weights_lb": [15.0]}
)
GUST = scenario_from_mapping(
    "short_gust", {"kind": "cosine_gust", "duration_s": 20.0, "start_s": 2.0, "length_s": 4.0, "peak_kmh": 10.0}
)
TAPS = 50


def _closed_form_pulse(model: RollModel, t: np.ndarray, Ts: float) -> np.ndarray:
    """(θ, θ') at ``t`` after one 1 N·m command held over [0, Ts), delayed by Td: scipy's expm, no cwstab code."""
    A = np.array([[0.0, 1.0], [-model.K / model.J, -model.B / model.J]])
    b = np.array([0.0, 1.0 / model.J])

    def forced(h: float) -> np.ndarray:
        M = np.zeros((3, 3))
        M[:2, :2], M[:2, 2] = A, b
        return np.asarray(scipy.linalg.expm(M * h)[:2, 2])

    out = np.zeros((2, t.size))
    for i, ti in enumerate(t):
        s = ti - model.delay
        if s <= 0.0:
            continue
        out[:, i] = forced(s) if s <= Ts else scipy.linalg.expm(A * (s - Ts)) @ forced(Ts)
    return out


@pytest.mark.parametrize("kind", ["angle", "rate"])
def test_intersample_pulse_response_is_the_closed_form(kind: str) -> None:
    """A fractional delay (1.037 s) puts the switch inside an interval; phases of a 10× lifted channel equal
    the closed-form response of the continuous plant at their own times, to 1e-12 of the peak."""
    model = dataclasses.replace(NOMINAL, Td=1.037)
    Ts, n = SETTINGS.mpc.Ts, 40
    sampler = ExactSampler(model, SETTINGS)
    peak = 0.0
    for j in (0, 3, 5, 9):
        off = j * Ts / 10 + (0.013 if j == 3 else 0.0)  # one phase with a latency off the sub-step grid
        got = channel_samples(sampler, SETTINGS, kind, off, None, n)
        ref = _closed_form_pulse(model, np.arange(n) * Ts - off, Ts)[0 if kind == "angle" else 1]
        peak = max(peak, float(np.max(np.abs(ref))))
        assert np.max(np.abs(got - ref)) <= 1e-12 * float(np.max(np.abs(ref)))
    assert peak > 0.0


def test_intersample_wind_response_is_a_plant_at_the_imu_rate() -> None:
    """The wind alone: the lifted channels equal SimplePlant run at Ts/10 with the same sub-step grid (the delay
    a multiple of Ts/10), θ and θ' at every fine sample, to 1e-10 of the peak."""
    r, n = 10, 120
    Ts = SETTINGS.mpc.Ts
    fine = SimplePlant(NOMINAL, Ts / r, 1e12, ImuNoise(0.0, 0), SETTINGS.sim.substeps // r)
    fine.reset(lambda tt: np.asarray(GUST.tau_w(np.asarray(tt), SETTINGS), dtype=float), n * r)
    th, om = np.zeros(n * r + 1), np.zeros(n * r + 1)
    for i in range(n * r):
        fine.advance(0.0)
        th[i + 1], om[i + 1] = fine.theta, fine.rate
    sampler = ExactSampler(NOMINAL, SETTINGS)
    for kind, ref in (("angle", th), ("rate", om)):
        for j in range(r):
            got = channel_samples(sampler, SETTINGS, kind, j * Ts / r, GUST, n)
            idx = np.arange(n) * r - j
            want = np.where(idx >= 0, ref[np.clip(idx, 0, None)], 0.0)
            assert np.max(np.abs(got - want)) <= 1e-10 * float(np.max(np.abs(ref)))
    # phase 0 of the angle is today's sampled roll (SimplePlant at Ts)
    today = responses(NOMINAL, SETTINGS, GUST, n)
    got0 = channel_samples(sampler, SETTINGS, "angle", 0.0, GUST, n)
    assert np.max(np.abs(got0 - today)) <= 1e-12 * float(np.max(np.abs(today)))


def test_tap_layout_holds_the_control_rate_angle() -> None:
    lay = TapLayout("angle", ratio=4, n_taps=12, n_fast=3)
    E = lay.basis()
    assert lay.lengths == (12, 3, 3, 3)
    assert TapLayout("rate", 4, 12, 3).lengths == (3, 3, 3, 3)
    z = np.zeros(lay.size)
    z[:12] = np.arange(1.0, 13.0)  # phase 0: the control-rate angle
    q = [Ej @ z for Ej in E]
    assert np.array_equal(q[0], np.arange(1.0, 13.0))
    assert all(not np.any(qj) for qj in q[1:])
    assert TapLayout("angle", 1, 12, 3).size == 12
    assert np.array_equal(TapLayout("angle", 1, 12, 3).basis()[0], np.eye(12))


@pytest.mark.slow  # SOCPs (seconds each)
@pytest.mark.parametrize("scenario", [STEP, GUST], ids=["step", "gust"])
def test_default_set_is_todays_and_the_general_socp_agrees(scenario: object) -> None:
    """The named set 'angle @ control rate' is today's causal_limit exactly (1e-9); the general multi-channel
    SOCP given the same single angle reaches the same settle, chatter and taps (to solver tolerance)."""
    sc = STEP if scenario is STEP else GUST
    today = causal_limit(NOMINAL, SETTINGS, sc, 34.0, n_taps=TAPS)
    sets = named_sets(SETTINGS)
    assert sets[0].name == BASE
    assert sets[0].channels is None
    table = sensor_set_limits(NOMINAL, SETTINGS, [sc], sets[:1], 34.0, n_taps=TAPS)
    got = table.limits[(sc.name, BASE)]
    assert got.settling_time_s == pytest.approx(today.settling_time_s, abs=1e-9)
    assert np.max(np.abs(got.q - today.q)) <= 1e-9 * np.max(np.abs(today.q))
    general = causal_limit(
        NOMINAL, SETTINGS, sc, 34.0, n_taps=TAPS, channels=[Channel("imu0.angle", "angle", 1, SIGMA)]
    )
    assert general.settling_time_s == pytest.approx(today.settling_time_s, abs=1e-9)
    assert general.chatter_Nm == pytest.approx(today.chatter_Nm, rel=1e-4)
    assert general.tip_noise_rms_m == pytest.approx(today.tip_noise_rms_m, rel=1e-4)
    assert np.max(np.abs(general.q - today.q)) <= 1e-4 * np.max(np.abs(today.q))


@pytest.mark.slow  # SOCPs (seconds each)
def test_angle_and_rate_q_replayed_on_the_plant() -> None:
    """Angle + gyro at 20 Hz: the chosen Q's torque Σ q_c ∗ d_c (each lifted channel's own exact wind response)
    applied to SimplePlant gives the SOCP's tip; its chatter is the cap's side of sqrt(Σ σ_c² ‖q_c‖²); the
    gyro FIRs' taps sum to 0; its torque stays within ±τmax; and it settles no later than the angle alone."""
    r = 2
    chans = [Channel("imu0.angle", "angle", r, SIGMA), Channel("imu0.rate", "rate", r, GYRO * math.sqrt(r))]
    res = causal_limit(NOMINAL, SETTINGS, STEP, 34.0, n_taps=TAPS, channels=chans, n_fast=5)
    alone = causal_limit(NOMINAL, SETTINGS, STEP, 34.0, n_taps=TAPS)
    assert math.isfinite(res.settling_time_s)
    assert res.settling_time_s <= alone.settling_time_s + 1e-9
    assert res.channels == ("imu0.angle[0]", "imu0.angle[1]", "imu0.rate[0]", "imu0.rate[1]")
    q = res.q.reshape(len(res.channels), TAPS)
    sig = np.array([SIGMA, SIGMA, GYRO * math.sqrt(r), GYRO * math.sqrt(r)])
    assert res.chatter_Nm == pytest.approx(float(np.sqrt(np.sum(sig[:, None] ** 2 * q**2))), rel=1e-12)
    assert res.chatter_Nm <= 34.0 * (1 + 1e-6)
    assert abs(float(q[2:].sum())) <= 1e-6 * float(np.abs(q[2:]).sum())
    n = round(STEP.duration_s / SETTINGS.mpc.Ts) + 1
    Ts = SETTINGS.mpc.Ts
    sampler = ExactSampler(NOMINAL, SETTINGS)
    d = [channel_samples(sampler, SETTINGS, c.kind, o, STEP, n) for c in chans for o in c.offsets(Ts)]
    u = sum(np.convolve(qc, dc)[:n] for qc, dc in zip(q, d, strict=True))
    # the torque bound holds on a small wind too (with a gyro, Q would otherwise command beyond τmax)
    assert float(np.max(np.abs(u))) <= SETTINGS.wing.tau_max_Nm * (1 + 1e-6)
    plant = SimplePlant(NOMINAL, Ts, 1e12, ImuNoise(0.0, 0), SETTINGS.sim.substeps)
    plant.reset(lambda tt: np.asarray(STEP.tau_w(np.asarray(tt), SETTINGS), dtype=float), n)
    theta = np.empty(n)
    for k in range(n):
        theta[k] = plant.theta
        plant.advance(float(u[k]))
    mc = MultiChannel(chans, NOMINAL, SETTINGS, TAPS, 5, responses(NOMINAL, SETTINGS, None, n))
    assert mc.names == res.channels
    h = responses(NOMINAL, SETTINGS, None, n)
    tip_rms = SETTINGS.wing.arm_m * math.sqrt(
        sum(s**2 * np.sum(np.convolve(h, qc)[:n] ** 2) for s, qc in zip(sig, q, strict=True))
    )
    assert res.tip_noise_rms_m == pytest.approx(tip_rms, rel=1e-9)
    from cwstab.metrics import plant_settling, settling_times

    t = np.arange(n) * Ts
    times, _ = settling_times(
        t, SETTINGS.wing.arm_m * theta, STEP.edges(), SIGMA * SETTINGS.wing.arm_m, plant_settling(NOMINAL, SETTINGS)
    )
    assert max(times) == pytest.approx(res.measured_settle_s, abs=1e-9)


def test_named_sets_and_the_gyro_default() -> None:
    sets = {s.name: s for s in named_sets(SETTINGS)}
    assert list(sets) == [BASE, "angle @ IMU rate", "angle + rate @ control rate", "angle + rate @ IMU rate"]
    ar = sets["angle + rate @ IMU rate"].channels or ()
    assert [(c.name, c.ratio) for c in ar] == [("imu0.angle", 10), ("imu0.rate", 10)]
    assert math.degrees(ar[1].sigma) == pytest.approx(0.0099 * math.sqrt(10), rel=1e-12)  # PX4: 0.0099 °/s at 10 Hz
    assert math.degrees(gyro_sigma(None, 1, 0.1)) == pytest.approx(0.0099, rel=1e-12)
    two = named_sets(SETTINGS, imu_rate_hz=20.0, two_imus=True)
    assert two[-1].name == "two IMUs angle + rate"
    assert [c.ratio for c in two[-1].channels or ()] == [2, 2, 2, 2]
    cfg = dataclasses.replace(
        SETTINGS,
        sensors=SensorSettings(imu=(ImuSettings(channels=("angle", "rate"), rate_hz=50.0, rate_sigma_deg_s=0.05),)),
    )
    s = {x.name: x for x in named_sets(cfg)}["angle + rate @ control rate"]
    assert math.degrees((s.channels or ())[1].sigma) == pytest.approx(0.05 / math.sqrt(5), rel=1e-12)
    assert parse_set("imu0.rate", cfg).channels == (Channel("imu0.rate", "rate", 5, math.radians(0.05)),)
    with pytest.raises(ConfigError, match=r"imu1\.angle"):
        parse_set("imu0.angle,imu1.angle", cfg)
    with pytest.raises(ConfigError, match="integer multiple"):
        named_sets(SETTINGS, imu_rate_hz=15.0)


def test_cli_fast_taps_default_matches_the_library() -> None:
    from cwstab.cli.limit import DEFAULT_FAST_TAPS as CLI_DEFAULT

    assert CLI_DEFAULT == DEFAULT_FAST_TAPS


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--causal-chatter", "34", "--sensor-set", "imu1.rate"], "imu1.rate"),
        (["--causal-chatter", "34", "--sensor-sets", "--imu-rate", "15"], "--imu-rate"),
        (["--sensor-sets"], "--causal-chatter"),
        (["--causal-chatter", "34", "--sensor-sets", "--fast-taps", "0"], "--fast-taps"),
    ],
)
def test_cli_bad_sensor_sets_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], named: str
) -> None:
    out = tmp_path / "x"
    code, _, err = run_cli(["limit", "--scenario", "step_15lb", *args, "--out", str(out)], capsys)
    assert code == 2, err
    assert err.count("\n") == 1
    assert err.startswith("cwstab: error:")
    assert named in err
    assert not out.exists()


def test_cli_config_rate_not_a_multiple_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[[sensors.imu]]\nchannels = ["angle", "rate"]\nrate_hz = 25.0\n', encoding="utf-8")
    out = tmp_path / "x"
    code, _, err = run_cli(
        ["limit", "--config", str(cfg), "--causal-chatter", "34", "--sensor-sets", "--out", str(out)], capsys
    )
    assert code == 2
    assert err.count("\n") == 1
    assert "rate_hz" in err
    assert not out.exists()


@pytest.mark.slow
def test_cli_writes_the_sensor_set_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[scenarios.tiny_step]\nkind = "weight_steps"\nduration_s = 12.0\ntimes_s = [2.0]\nweights_lb = [15.0]\n',
        encoding="utf-8",
    )
    out = tmp_path / "lim"
    argv = ["limit", "--config", str(cfg), "--scenario", "tiny_step", "--reaction", "0", "--causal-chatter", "34"]
    argv += ["--sensor-sets", "--imu-rate", "20", "--taps", "30", "--fast-taps", "3", "--out", str(out)]
    code, _stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    md = (out / "limit.md").read_text(encoding="utf-8")
    assert "## The causal limit per sensor set" in md
    row = next(line for line in md.splitlines() if line.startswith("| tiny_step | ") and line.count("|") == 6)
    cells = [float(c) for c in row.strip("|").split("|")[1:]]
    assert cells[2] <= cells[0] + 1e-9
    assert cells[3] <= min(cells[1], cells[0]) + 1e-9
    rows = (out / "causal_sensor_sets.csv").read_text(encoding="utf-8").splitlines()
    assert rows[0].startswith("scenario,sensor_set,channels,")
    assert len(rows) == 1 + 4
    lifted = "imu0.angle[0] imu0.angle[1] imu0.rate[0] imu0.rate[1]"
    assert rows[4].startswith(f"tiny_step,angle + rate @ IMU rate,{lifted},")
    assert float(rows[4].split(",")[7]) == cells[3]
    assert "Reproduce: `cwstab limit --config" in md
    assert "--sensor-sets --imu-rate 20" in md
