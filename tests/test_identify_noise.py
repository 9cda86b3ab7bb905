"""Sensor noise identified from the logs (issue 21 item 2): estimators, model.toml's [noise], design's choice of σ."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cwstab.artifacts.model_toml import NoiseEntry, NoiseValue, read_model_file
from cwstab.config import Settings
from cwstab.errors import ModelError
from cwstab.identify.noise import (
    BIAS_INSTABILITY_FACTOR,
    adev_interval,
    allan_deviation,
    gyro_noise,
    quantum,
    rest_mask,
    rest_sigma,
    white_sigma,
)
from cwstab.identify.noise_logs import ulog_gyro
from cwstab.model import RollModel
from cwstab.simlog import SimLogSettings, make_inputs, simulate_roll
from cwstab.steps.design_noise import choose_noise
from cwstab.steps.identify import identify_step

PX4 = Path(__file__).parent / "data" / "px4"


def test_white_sigma_covers_the_true_sigma_under_a_smooth_signal() -> None:
    """Gaussian and uniform (quantisation-like) white noise on a slow signal: the 95 % interval covers σ ≈ 95 %."""
    rng = np.random.default_rng(1)
    k = np.arange(2000)
    for draw in (rng.standard_normal, lambda n: math.sqrt(12.0) * (rng.random(n) - 0.5)):
        hits = 0
        for _ in range(300):
            x = 0.3 * np.sin(2e-3 * k) + 0.01 * draw(k.size)
            e = white_sigma(x)
            assert e is not None
            hits += e.contains(0.01)
            assert e.white
        assert 0.91 <= hits / 300 <= 0.99


def test_white_sigma_flags_correlated_noise() -> None:
    """A moving average of white noise is not white at the sample rate: first and second differences disagree."""
    rng = np.random.default_rng(2)
    x = np.convolve(rng.standard_normal(5000), np.ones(4) / 4, mode="valid")
    e = white_sigma(x)
    assert e is not None
    assert not e.white


def test_rest_sigma_and_quantum() -> None:
    rng = np.random.default_rng(3)
    x = 1e-3 * np.arange(500) + 0.02 * rng.standard_normal(500)
    r = rest_sigma(x)
    assert r is not None
    assert r.low < 0.02 < r.high
    q = 0.01 * np.round(rng.standard_normal(300) / 0.01 * 0.1)
    assert quantum(q) == pytest.approx(0.01)
    assert quantum(rng.standard_normal(300)) is None


def test_allan_deviation_matches_the_closed_form() -> None:
    """White rate noise σ plus a rate random walk K: σ_A² = σ² Ts / τ + K² τ / 3 (IEEE Std 952).

    Within 12 % up to τ = T/100 (about 100 clusters: a 10 % standard error), and the χ² interval covers the
    closed form at 90 % of all τ up to T/9.
    """
    rng = np.random.default_rng(4)
    Ts, sigma, K, n = 0.004, 0.003, 5e-4, 200_000
    w = sigma * rng.standard_normal(n) + np.cumsum(K * math.sqrt(Ts) * rng.standard_normal(n))
    tau, adev = allan_deviation(w, Ts)
    closed = np.sqrt(sigma**2 * Ts / tau + K**2 * tau / 3.0)
    ok = tau <= n * Ts / 100
    assert ok.sum() > 20
    assert np.max(np.abs(adev[ok] / closed[ok] - 1.0)) < 0.12
    bounds = [adev_interval(float(a), n, round(t / Ts)) for a, t in zip(adev, tau, strict=True)]
    assert np.mean([lo <= c <= hi for (lo, hi), c in zip(bounds, closed, strict=True)]) >= 0.9
    # the non-overlapping definition, computed the long way, at one cluster size
    m = 250
    means = w[: n // m * m].reshape(-1, m).mean(axis=1)
    direct = math.sqrt(0.5 * np.mean(np.diff(means) ** 2))
    (one,) = allan_deviation(w, Ts, np.array([m * Ts]))[1]
    assert one == pytest.approx(direct, rel=0.05)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gyro_noise_recovers_sigma_bias_and_floor(seed: int) -> None:
    """A gyro at rest with a handled stretch: white σ within 10 %, the bias within 0.05 °/s, the floor below it."""
    rng = np.random.default_rng(seed)
    Ts, n = 0.004, 30_000
    sigma, bias = math.radians(0.2), math.radians(0.3)
    w = bias + sigma * rng.standard_normal(n) + np.cumsum(math.radians(2e-3) * math.sqrt(Ts) * rng.standard_normal(n))
    moving = slice(2_000, 4_500)
    w[moving] += math.radians(30.0) * np.sin(np.linspace(0.0, 6 * math.pi, 2_500))
    mask = rest_mask(w, Ts)
    assert not mask[moving].any()
    assert mask[6_000:].all()
    g = gyro_noise(w, Ts)
    assert g is not None
    assert g.bias is not None
    assert g.bias_instability is not None
    assert g.sigma.value == pytest.approx(sigma, rel=0.1)
    assert abs(math.degrees(g.bias - bias)) < 0.05
    assert g.bias_low is not None
    assert g.bias_high is not None
    assert g.bias_low < g.bias < g.bias_high
    assert g.sigma_avg is not None
    assert g.sigma_avg.value == pytest.approx(sigma / math.sqrt(25), rel=0.15)
    assert g.bias_instability * BIAS_INSTABILITY_FACTOR < g.sigma.value


def _true_states(model: RollModel, Ts: float, tau_m: np.ndarray, tau_d: np.ndarray) -> np.ndarray:
    """(θ, θ') at each sample (the discrete model that simulate_roll uses, both states kept)."""
    dm = model.discretize(Ts)
    n = tau_m.size
    pad = np.concatenate(([tau_m[0]], tau_m))
    idx = np.arange(n)
    u0, u1 = (pad[np.clip(idx - kd, -1, None) + 1] for kd in (dm.kd, dm.kd + 1))
    x, out = np.zeros(2), np.empty((n, 2))
    for k in range(n):
        out[k] = x
        x = dm.A @ x + dm.B0 * u0[k] + dm.B1 * u1[k] + dm.Bw * tau_d[k]
    return out


def _write_log(path: Path, seed: int, angle_deg: float, rate_deg_s: float, bias_deg_s: float) -> None:
    model, Ts = RollModel.nominal(), 0.02
    s = SimLogSettings(kind="steps", duration_s=60.0, rate_hz=50.0, seed=seed)
    t = Ts * np.arange(round(60.0 / Ts) + 1)
    tau_m, tau_d = make_inputs(s, t, 5.5)
    x = _true_states(model, Ts, tau_m, tau_d)
    assert np.allclose(x[:, 0], simulate_roll(model, Ts, tau_m, tau_d), atol=1e-12)
    rng = np.random.default_rng([seed, 21])
    roll = np.degrees(x[:, 0]) + angle_deg * rng.standard_normal(t.size)
    rate = np.degrees(x[:, 1]) + bias_deg_s + rate_deg_s * rng.standard_normal(t.size)
    rows = ["time_s,roll_deg,roll_rate_deg_s,motor_torque_Nm,disturbance_torque_Nm"]
    rows += [
        f"{a:.9g},{b:.9g},{c:.9g},{d:.9g},{e:.9g}" for a, b, c, d, e in zip(t, roll, rate, tau_m, tau_d, strict=True)
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_identify_writes_the_noise_of_simulated_logs(tmp_path: Path, seed: int) -> None:
    """Simulated motor-step logs with known σ (angle 0.15°, rate 0.1 °/s, bias 0.3 °/s): [noise] within 10 %."""
    log = tmp_path / "steps.csv"
    _write_log(log, seed, 0.15, 0.1, 0.3)
    out = tmp_path / "model.toml"
    identify_step([log], out=out, report=tmp_path / "report" if seed == 1 else None)
    if seed == 1:
        md = (tmp_path / "report" / "identify.md").read_text(encoding="utf-8")
        assert "## Sensor noise" in md
        assert "gyro bias" in md
    nz = read_model_file(out).noise
    assert nz is not None
    assert nz.angle_sigma is not None
    assert nz.rate_sigma is not None
    assert nz.bias is not None
    assert math.degrees(nz.angle_sigma.value) == pytest.approx(0.15, rel=0.1)
    assert math.degrees(nz.rate_sigma.value) == pytest.approx(0.1, rel=0.1)
    assert abs(math.degrees(nz.bias.value) - 0.3) < 0.05
    assert nz.angle_white


def test_model_toml_noise_is_validated(tmp_path: Path) -> None:
    """[noise] round-trips; a file without it still loads; a bad value is one line naming file and key."""
    base = "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n"
    old = tmp_path / "old.toml"
    old.write_text(base, encoding="utf-8")
    assert read_model_file(old).noise is None
    good = tmp_path / "good.toml"
    good.write_text(base + "\n[noise]\nangle_sigma_rad = 0.002\nangle_ci95 = [0.0019, 0.0021]\n", encoding="utf-8")
    nz = read_model_file(good).noise
    assert nz is not None
    assert nz.angle_sigma == NoiseValue(0.002, 0.0019, 0.0021)
    for bad, key in (
        ("angle_sigma_rad = -0.002", "noise.angle_sigma_rad"),
        ('angle_sigma_rad = "x"', "noise.angle_sigma_rad"),
        ("angle_sigma_rad = 0.002\nangle_ci95 = [0.003, 0.004]", "noise.angle_ci95"),
        ("rate_sigma_rad_s = nan", "noise.rate_sigma_rad_s"),
        ('angle_white = "no"', "noise.angle_white"),
    ):
        p = tmp_path / "bad.toml"
        p.write_text(base + "\n[noise]\n" + bad + "\n", encoding="utf-8")
        with pytest.raises(ModelError, match=key) as exc:
            read_model_file(p)
        assert "\n" not in str(exc.value)
        assert str(p) in str(exc.value)


def test_choose_noise() -> None:
    """auto keeps a configured σ the data agree with, or one the user set; else it takes the identified one."""
    s = Settings()
    inside = NoiseEntry(angle_sigma=NoiseValue(*np.radians([0.1006, 0.0987, 0.1026])))
    outside = NoiseEntry(angle_sigma=NoiseValue(*np.radians([0.3, 0.29, 0.31])))
    coloured = NoiseEntry(angle_sigma=NoiseValue(*np.radians([0.3, 0.29, 0.31])), angle_white=False)
    assert choose_noise(s, None)[0] is s
    assert choose_noise(s, inside)[0] is s
    assert choose_noise(s, outside, explicit=True)[0] is s
    assert choose_noise(s, outside, "config")[0] is s
    assert choose_noise(s, coloured)[0] is s
    for mode, entry in (("auto", outside), ("identified", inside), ("identified", coloured)):
        got, choice = choose_noise(s, entry, mode)
        assert choice.origin == "identified"
        assert got.noise.imu_sigma_deg == pytest.approx(math.degrees(entry.angle_sigma.value))  # type: ignore[union-attr]


def test_px4_gyro_noise_as_documented() -> None:
    """sample.ulg (real AUAV-X2.1, on the bench after being handled): the figures docs/identify.md states."""
    got = ulog_gyro(str(PX4 / "sample.ulg"), None)
    assert got is not None
    w, Ts, name = got
    assert name == "sensor_combined.gyro_rad[0]"
    assert Ts == pytest.approx(0.004, rel=1e-3)
    g = gyro_noise(w, Ts)
    assert g is not None
    assert g.bias is not None
    assert g.bias_instability is not None
    assert g.sigma_avg is not None
    assert g.rest_s == pytest.approx(61.0, abs=1.0)
    assert math.degrees(g.sigma.value) == pytest.approx(0.0323, abs=5e-4)
    assert g.sigma.low < g.sigma.value < g.sigma.high
    assert math.degrees(g.bias) == pytest.approx(-0.0741, abs=5e-4)
    assert math.degrees(g.sigma_avg.value) == pytest.approx(0.0099, abs=5e-4)
    assert math.degrees(g.bias_instability) == pytest.approx(0.0036, abs=3e-4)


MODEL_03 = (
    "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n\n[noise]\n"
    f"angle_sigma_rad = {math.radians(0.3)!r}\nangle_ci95 = [{math.radians(0.29)!r}, {math.radians(0.31)!r}]\n"
)


@pytest.mark.slow
def test_design_uses_the_identified_sigma(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """design --noise auto takes a [noise] σ the config does not match, says so, and compare --design accepts it."""
    from cli_helpers import run_cli

    from cwstab.artifacts.design_json import read_design_json
    from cwstab.steps.compare import _same_settings

    model = tmp_path / "model.toml"
    model.write_text(MODEL_03, encoding="utf-8")
    out = tmp_path / "d"
    code, _, err = run_cli(["design", str(model), "--out", str(out)], capsys)
    assert code == 0, err
    doc = read_design_json(out / "design.json")
    assert doc["settings"]["noise"]["imu_sigma_deg"] == pytest.approx(0.3)
    assert "identified from the logs" in (out / "design.md").read_text(encoding="utf-8")
    assert "identified (model.toml [noise]" in doc["model"]["source"]
    empty = tmp_path / "empty.toml"
    empty.write_text("", encoding="utf-8")
    explicit = tmp_path / "explicit.toml"
    explicit.write_text("[noise]\nimu_sigma_deg = 0.1\n", encoding="utf-8")
    from cwstab.artifacts.design_json import load_design

    designed = load_design(out / "design.json").settings
    assert _same_settings(empty, designed)
    assert not _same_settings(explicit, designed)
    # a σ the user set wins over the identified one (the option or the config file)
    for extra in (["--imu-sigma-deg", "0.1"], ["--config", str(explicit)]):
        code, _, err = run_cli(["design", str(model), "--out", str(tmp_path / "e"), *extra], capsys)
        assert code == 0, err
        kept = read_design_json(tmp_path / "e" / "design.json")
        assert kept["settings"]["noise"]["imu_sigma_deg"] == 0.1
        assert "as set by the user" in (tmp_path / "e" / "design.md").read_text(encoding="utf-8")
    for bad in (["--imu-sigma-deg", "-1"], ["--noise", "identified", "--imu-sigma-deg", "0.2"], ["--noise", "x"]):
        code, _, err = run_cli(["design", str(model), "--out", str(tmp_path / "bad"), *bad], capsys)
        assert code == 2
        assert err.startswith("cwstab: error: ")
        assert err.count("\n") == 1
        assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_identify_px4_log_writes_gyro_noise_and_design_keeps_a_non_white_angle(tmp_path: Path) -> None:
    """sample_log_small.ulg: [noise] has the gyro (0.146 °/s, docs/identify.md); its filtered attitude is not white,
    so design --noise auto keeps the configured σ."""
    out = tmp_path / "model.toml"
    identify_step([PX4 / "sample_log_small.ulg"], out=out)
    nz = read_model_file(out).noise
    assert nz is not None
    assert nz.rate_sigma is not None
    assert nz.bias is not None
    assert nz.rate_sigma.low < math.radians(0.146) < nz.rate_sigma.high
    assert math.degrees(nz.bias.value) == pytest.approx(0.258, abs=0.005)
    assert not nz.angle_white
    settings, choice = choose_noise(Settings(), nz)
    assert choice.origin == "config"
    assert settings.noise.imu_sigma_deg == 0.1
    assert "not white" in choice.reason


def test_log_reads_a_rate_column(tmp_path: Path) -> None:
    """roll_rate_deg_s (or a --columns rate=... mapping) is read in rad/s and cropped with the log."""
    from cwstab.logs import crop_log, load_log

    rows = ["time_s,roll_deg,gyro_x,motor_torque_Nm"] + [f"{0.02 * i:.2f},0,{i % 3},0" for i in range(100)]
    p = tmp_path / "g.csv"
    p.write_text("\n".join(rows) + "\n", encoding="utf-8")
    assert load_log(p).rate is None
    lg = load_log(p, {"rate_deg": "gyro_x"})
    assert lg.rate is not None
    assert lg.rate[:3] == pytest.approx(np.radians([0.0, 1.0, 2.0]))
    cropped = crop_log(lg, 1.0, None)
    assert cropped.rate is not None
    assert cropped.rate.size == cropped.n
