"""The causal (LTI) limit (cwstab.limit.causal): the default design's own Q checked against it, the chosen Q
replayed on the simulator, the chatter definition shared with the tuner, and the bad inputs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import ConfigError
from cwstab.limit import causal_limit
from cwstab.limit.causal import CausalProblem, noise_to_torque, responses
from cwstab.limit.youla import YoulaReplay
from cwstab.metrics import SettlingSpec, settling_times
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import scenario_from_mapping
from cwstab.tune.evaluate import chatter_rms

pytestmark = pytest.mark.slow  # SOCPs of the causal limit (seconds each): make test, not make check

SETTINGS = Settings()
NOMINAL = RollModel.nominal()
SIGMA = math.radians(SETTINGS.noise.imu_sigma_deg)
# a short gust keeps the SOCPs small: 1 − cos to 10 km/h over 4 s from t = 2 s, 15 s run (the default MPC settles
# 6.6 s / 7.1 s after its start, κ = 0 / 3, the causal limits 4.0 s / 4.3 s: the same figures as from a 25 s run,
# whose SOCPs took 2.5 times the CPU; measured 2026-12-20)
GUST = scenario_from_mapping(
    "short_gust", {"kind": "cosine_gust", "duration_s": 15.0, "start_s": 2.0, "length_s": 4.0, "peak_kmh": 10.0}
)
TAPS = 120


@pytest.fixture(scope="module")
def default_q() -> np.ndarray:
    # the probe's noise-free readings repeat while the delayed plant is still: no frozen-IMU check on them
    probe = dataclasses.replace(SETTINGS, safety=dataclasses.replace(SETTINGS.safety, stale_samples=0))
    design = design_estimation_mpc(NOMINAL, probe)
    return noise_to_torque(EstimationMPC(design, None, name="mpc_unconstrained"), NOMINAL, probe, 600)


def test_a_probe_the_gate_rejects_is_an_error() -> None:
    design = design_estimation_mpc(NOMINAL, SETTINGS)  # stale detection on: the still plant's 0.0 repeats
    with pytest.raises(ConfigError, match=r"rejected \d+ probe readings"):
        noise_to_torque(EstimationMPC(design, None, name="mpc_unconstrained"), NOMINAL, SETTINGS, 60)


def test_chatter_is_the_tuners(default_q: np.ndarray) -> None:
    """σ‖q‖ of the default's closed-loop noise-to-torque response is the tuner's Lyapunov chatter."""
    lyap = chatter_rms(design_estimation_mpc(NOMINAL, SETTINGS), SIGMA)
    assert SIGMA * float(np.linalg.norm(default_q)) == pytest.approx(lyap, rel=1e-6)


def _mean_settle(q: np.ndarray, kappa: float) -> float:
    """The settle of q's noise-free gust response with metrics.py's band less κ × its tip noise RMS, s."""
    n = round(GUST.duration_s / SETTINGS.mpc.Ts) + 1
    h = responses(NOMINAL, SETTINGS, None, n)
    d = responses(NOMINAL, SETTINGS, GUST, n)
    arm = SETTINGS.wing.arm_m
    tip = arm * (d + np.convolve(np.convolve(h, q[:n])[:n], d)[:n])
    tipn = SIGMA * arm * float(np.linalg.norm(np.convolve(h, q)[:n]))
    t = np.arange(n, dtype=float) * SETTINGS.mpc.Ts
    band = settling_times(t, tip, GUST.edges(), SIGMA * arm)[1][0]
    out = np.flatnonzero(np.abs(tip) > band - kappa * tipn)
    return float((out[-1] + 1) * SETTINGS.mpc.Ts - GUST.edges()[0]) if out.size else 0.0


@pytest.mark.parametrize("kappa", [0.0, 3.0])
def test_the_default_design_is_inside_the_problem(default_q: np.ndarray, kappa: float) -> None:
    """The default MPC is an LTI controller: its own Q (truncated) meets the SOCP's constraints where it
    settles, and the causal limit at its chatter is no slower than it (nor at a larger cap than at its own)."""
    chatter = SIGMA * float(np.linalg.norm(default_q))
    own = _mean_settle(default_q, kappa)
    pb = CausalProblem(NOMINAL, SETTINGS, GUST, chatter * 1.01, [], TAPS, kappa, 1.1, SettlingSpec())
    offset = round(own / SETTINGS.mpc.Ts)
    assert pb._accept(default_q[:TAPS] / pb.qs, offset)
    lim = causal_limit(NOMINAL, SETTINGS, GUST, chatter * 1.01, n_taps=TAPS, noise_margin=kappa)
    assert lim.settling_time_s <= own + 1e-9
    assert lim.chatter_Nm <= chatter * 1.01 * (1 + 1e-6)
    wider = causal_limit(NOMINAL, SETTINGS, GUST, chatter * 1.5, n_taps=TAPS, noise_margin=kappa)
    assert wider.settling_time_s <= lim.settling_time_s
    if kappa == 0.0:  # the linear controller does better than the default MPC here
        assert lim.settling_time_s < own - 1.0


def test_replayed_on_the_simulator() -> None:
    """The Q the SOCP chose, run as a controller through the fine-step simulator (noise-free), gives the response
    the SOCP predicted, and settles (in the SOCP's band) at the limit and not a sample earlier."""
    lim = causal_limit(NOMINAL, SETTINGS, GUST, 30.0, n_taps=TAPS, noise_margin=0.0)
    assert math.isfinite(lim.settling_time_s)
    assert lim.q.size == TAPS
    quiet = dataclasses.replace(SETTINGS, noise=dataclasses.replace(SETTINGS.noise, imu_sigma_deg=0.0))
    Ts = SETTINGS.mpc.Ts
    h = responses(NOMINAL, SETTINGS, None, 400)
    res = simulate(YoulaReplay(lim.q, h, Ts, SETTINGS.wing.tau_max_Nm), make_plant(NOMINAL, quiet, Ts), GUST, quiet)
    pb = CausalProblem(NOMINAL, SETTINGS, GUST, 30.0, [], TAPS, 0.0, 1.1, SettlingSpec())
    predicted = pb.data[0][0] + pb.data[0][1] @ (lim.q / pb.qs)
    assert np.max(np.abs(res.tip - predicted)) < 1e-6
    band = pb.windows[0].band
    k0 = pb.windows[0].k0
    out = np.flatnonzero(np.abs(res.tip[k0:]) > band)
    replay_settle = (out[-1] + 1) * Ts if out.size else 0.0
    assert replay_settle == pytest.approx(lim.settling_time_s, abs=Ts + 1e-9)
    # one sample earlier no Q is feasible (the bisection's other side)
    assert pb.feasible(round(lim.settling_time_s / Ts) - 1) is None
    assert np.all(np.abs(res.tau_cmd) <= SETTINGS.wing.tau_max_Nm)


def test_bad_inputs() -> None:
    with pytest.raises(ConfigError, match="chatter cap"):
        causal_limit(NOMINAL, SETTINGS, GUST, 0.0)
    with pytest.raises(ConfigError, match="stable"):
        causal_limit(dataclasses.replace(NOMINAL, B=0.0), SETTINGS, GUST, 30.0, n_taps=TAPS)
    with pytest.raises(ConfigError, match="noise_margin"):
        causal_limit(NOMINAL, SETTINGS, GUST, 30.0, n_taps=TAPS, noise_margin=-1.0)
    # an RMS torque above τmax caps nothing; a margin of 1e3 noise standard deviations leaves no band
    with pytest.raises(ConfigError, match="chatter cap"):
        causal_limit(NOMINAL, SETTINGS, GUST, 2 * SETTINGS.wing.tau_max_Nm, n_taps=TAPS)
    with pytest.raises(ConfigError, match="noise_margin"):
        causal_limit(NOMINAL, SETTINGS, GUST, 30.0, n_taps=TAPS, noise_margin=1e3)


@pytest.mark.parametrize(
    ("args", "named"),
    [(["--causal-chatter", "1e9"], "--causal-chatter"), (["--noise-margin", "1e9"], "--noise-margin")],
)
def test_cli_numbers_beyond_their_range_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], named: str
) -> None:
    out = tmp_path / "x"
    code, _, err = run_cli(["limit", "--scenario", "step_15lb", *args, "--out", str(out)], capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert named in err
    assert "Traceback" not in err
    assert not out.exists()


# step_15lb cut to 25 s (the step at 5 s instead of 10 s of 60): the same limits (settle 1.7 s, causal 3.1 s at
# 12.68 N·m) from SOCPs of 250 instead of 600 samples, 4 s of CPU instead of 33 (measured 2026-12-20)
SHORT_STEP = '[scenarios.step_15lb]\nkind = "weight_steps"\nduration_s = 25.0\ntimes_s = [5.0]\nweights_lb = [15.0]\n'


def test_cli_writes_the_causal_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "lim"
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT_STEP)
    argv = ["limit", "--scenario", "step_15lb", "--config", str(cfg), "--reaction", "0", "--causal-chatter", "34"]
    code, stdout, _ = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 0, stdout
    assert "causal limit" in stdout
    rows = (out / "causal_limit.csv").read_text(encoding="utf-8").splitlines()
    assert rows[0].split(",")[:2] == ["scenario", "chatter_cap_Nm"]
    assert rows[1].startswith("step_15lb,34,3,")
    settle = float(rows[1].split(",")[5])
    assert 1.7 <= settle < 3.6  # above the oracle, below the default MPC (bench_causal: 3.1 s)
    assert "## The causal limit" in (out / "limit.md").read_text(encoding="utf-8")
    code, _, err = run_cli(["limit", "--causal-chatter", "-3", "--out", str(tmp_path / "x")], capsys)
    assert code != 0
    assert "--causal-chatter" in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
