"""Every number's range (issue 19, item 4): numbers beyond sense, inside what was accepted before.

Each reproduction of the issue: ``limit`` with τmax = 1e20, with mpc.Ts = 1e-4, with a 10-hour
scenario and with two edges 0.5 s apart; turbulence ``length_m`` = 1e6 and 1e308; a covariance
diagonal of 1e300; ``simulate-log --weight-lb 1e308``; ``convert --from nan``. Either a finite
answer or cwstab's one-line error (exit 2, nothing written) that states the range or the size.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli

from cwstab.artifacts.model_toml import read_model_file
from cwstab.config import Settings, load_settings
from cwstab.errors import ConfigError, LogError, ModelError
from cwstab.limit.oracle import scenario_limit
from cwstab.metrics import settling_times
from cwstab.model import RollModel
from cwstab.ranges import MAX_LP_COEFFICIENTS
from cwstab.simulate.scenarios import scenario_from_mapping, select_scenarios
from cwstab.sweep.ensemble import read_covariance
from cwstab.ulog import load_ulog

DATA = Path(__file__).resolve().parent / "data" / "px4"


def _one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1, err
    assert err.startswith("cwstab: error: "), err
    for w in words:
        assert w in err, err


def _with_tau_max(s: Settings, tau_max: float) -> Settings:
    return dataclasses.replace(s, wing=dataclasses.replace(s.wing, tau_max_Nm=tau_max))


@pytest.mark.slow  # two oracle runs (about 7 s each on a busy machine)
def test_limit_with_tau_max_1e20_solves_like_an_inactive_bound() -> None:
    """AssertionError (oracle.py:107) before: the LP's coefficients spanned 16 decades."""
    s = Settings()
    (sc,) = select_scenarios(s, ["step_15lb"])
    huge = scenario_limit(RollModel.nominal(), _with_tau_max(s, 1e20), sc, 0.0)
    large = scenario_limit(RollModel.nominal(), _with_tau_max(s, 1e14), sc, 0.0)
    assert math.isfinite(huge.peak_tip_m)
    assert huge.peak_tip_m == pytest.approx(large.peak_tip_m, rel=1e-6)  # the bound is inactive at both
    assert huge.settling_time_s == large.settling_time_s


@pytest.mark.parametrize(
    ("config", "size"),
    [
        ("[mpc]\nTs = 1e-4\n", "2.18 TiB"),  # "Unable to allocate 373 GiB" before
        (
            '[scenarios.long]\nkind = "weight_steps"\nduration_s = 36000.0\ntimes_s = [10.0]\nweights_lb = [15.0]\n',
            "965 GiB",  # the allocation that failed before
        ),
    ],
    ids=["Ts_1e-4", "ten_hours"],
)
def test_limit_refuses_an_lp_beyond_the_budget_with_its_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], config: str, size: str
) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(config, encoding="utf-8")
    scenario = "long" if "long" in config else "step_15lb"
    out = tmp_path / "out"
    argv = ["limit", "--config", str(cfg), "--scenario", scenario, "--reaction", "0", "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    _one_line_error(code, err, "coefficients", size, f"{MAX_LP_COEFFICIENTS:.3g}")
    assert not out.exists()


def test_limit_with_edges_closer_than_the_dwell_settles_as_compare_counts() -> None:
    """Two edges 0.5 s apart (fine in compare): IndexError (oracle.py:116) before."""
    s = Settings()
    table = {"kind": "weight_steps", "duration_s": 10.0, "times_s": [1.0, 1.5], "weights_lb": [15.0, 30.0]}
    r = scenario_limit(RollModel.nominal(), s, scenario_from_mapping("two", table), 0.0)
    first, second = r.edges
    # the window of the first edge is shorter than the 1 s dwell: settled only if it never leaves the band
    want = settling_times(first.t, first.tip_settle, np.array([1.0]), 0.0)[0][0]
    assert first.settling_time_s == want
    assert math.isfinite(second.settling_time_s)
    assert r.settling_time_s == max(first.settling_time_s, second.settling_time_s)
    # an edge before the next sample: no window, NaN (as settling_times), left out of the worst
    table = {"kind": "weight_steps", "duration_s": 10.0, "times_s": [1.01, 1.05], "weights_lb": [15.0, 30.0]}
    r = scenario_limit(RollModel.nominal(), s, scenario_from_mapping("close", table), 0.0)
    assert math.isnan(r.edges[0].settling_time_s)
    assert r.settling_time_s == r.edges[1].settling_time_s


@pytest.mark.parametrize("length", ["1e6", "1e308", "2e4"])
def test_turbulence_length_beyond_its_range_is_refused(tmp_path: Path, length: str) -> None:
    """LinAlgError (1e6) and OverflowError (1e308) before."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[scenarios.t]\nkind = "turbulence"\nduration_s = 20.0\nmean_kmh = 8.0\nlength_m = {length}\n')
    with pytest.raises(ConfigError, match=r"length_m: expected <= 10000") as exc:
        select_scenarios(load_settings(cfg), ["t"])
    assert "\n" not in str(exc.value)


def test_turbulence_slow_advection_is_refused_and_the_range_edge_runs() -> None:
    slow = {"kind": "turbulence", "duration_s": 5.0, "mean_kmh": 8.0, "length_m": 1e4, "airspeed_kmh": 1.0}
    with pytest.raises(ConfigError, match=r"L_v/V <= 10000 s"):
        scenario_from_mapping("t", slow)
    edge = scenario_from_mapping("t", {**slow, "airspeed_kmh": 3.6})  # T = 1e4 s: the largest accepted
    tau = edge.tau_w(np.linspace(0.0, 5.0, 51), Settings())
    assert np.all(np.isfinite(tau))


MODEL = "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n"


@pytest.mark.parametrize(
    ("table", "name"),
    [
        ('[covariance]\nnames = ["J", "K"]\nmatrix = [[1e300, 0.0], [0.0, 1.0]]\n', "J"),
        ('[covariance]\nnames = ["J", "Td"]\nmatrix = [[1.0, 0.0], [0.0, 1e4]]\n', "Td"),
        ("[stderr]\nJ = 1.0\nB = 1e300\n", "B"),
    ],
    ids=["cov_J_1e300", "cov_Td_100s", "stderr_B_1e300"],
)
def test_a_spread_wider_than_the_parameter_range_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, name: str
) -> None:
    """A covariance diagonal of 1e300 gave a ValueError in sweep before."""
    m = tmp_path / "m.toml"
    m.write_text(MODEL + table, encoding="utf-8")
    with pytest.raises(ModelError, match=f"standard deviation of {name}"):
        read_covariance(m)
    if table.startswith("[covariance]"):
        with pytest.raises(ModelError, match=f"standard deviation of {name}"):
            read_model_file(m)
    out = tmp_path / "out"
    code, _, err = run_cli(["sweep", "--model", str(m), "--samples", "4", "--out", str(out)], capsys)
    _one_line_error(code, err, str(m), f"standard deviation of {name}")
    assert not out.exists()


def test_simulate_log_weight_beyond_range_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Exit 0 with 1 351 inf/NaN rows before."""
    out = tmp_path / "log.csv"
    code, _, err = run_cli(["simulate-log", str(out), "--weight-lb", "1e308", "--duration", "5"], capsys)
    _one_line_error(code, err, "weight_lb", "1e+06")
    assert not out.exists()


@pytest.mark.parametrize("opt", ["t_from", "t_to"])
def test_convert_nan_bound_is_refused(opt: str) -> None:
    """``--from nan`` / ``--to nan`` exited 0 and ignored the bound before."""
    with pytest.raises(LogError, match=r"--from|--to") as exc:
        load_ulog(DATA / "sample_log_small.ulg", torque_scale=1.0, **{opt: math.nan})  # type: ignore[arg-type]
    assert "finite" in str(exc.value)
    with pytest.raises(LogError, match="expected --to > --from"):
        load_ulog(DATA / "sample_log_small.ulg", torque_scale=1.0, t_from=3.0, t_to=2.0)


def test_convert_cli_nan_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.csv"
    argv = ["convert", str(DATA / "sample_log_small.ulg"), "--out", str(out), "--torque-scale", "1", "--from", "nan"]
    code, _, err = run_cli(argv, capsys)
    _one_line_error(code, err, "--from")
    assert not out.exists()


LONG = '[scenarios.long]\nkind = "weight_steps"\nduration_s = 36000.0\ntimes_s = [10.0]\nweights_lb = [15.0]\n'


def test_compare_refuses_a_run_beyond_the_sample_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """10 hours at Ts = 1e-4 s: 3.6e8 samples (about 21 GiB of trajectories) refused before any array."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("[mpc]\nTs = 1e-4\n\n[pid]\nTs = 1e-4\n\n" + LONG, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["compare", "--config", str(cfg), "--scenario", "long", "--controller", "pid", "--out", str(out)]
    code, _, err = run_cli(argv, capsys)
    _one_line_error(code, err, "3.6e+08 samples", "GiB", "budget of 1e+07")
    assert not out.exists()


def test_sweep_refuses_a_chunk_beyond_the_batch_budget(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 10-hour scenario in chunks of 100 plants: 3.6e7 samples × plants, the size stated, a chunk size offered."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sweep]\nworkers = 1\nchunk_size = 100\n\n" + LONG, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(cfg), "--scenario", "long", "--source", "nominal", "--samples", "100"]
    code, _, err = run_cli([*argv, "--controller", "pid", "--out", str(out)], capsys)
    _one_line_error(code, err, "360001 samples × 100 plants", "run at most 55 plants together")
    assert not out.exists()


def test_causal_limit_refuses_its_matrices_beyond_the_budget() -> None:
    from cwstab.limit.causal import causal_limit

    s = Settings()
    fine = dataclasses.replace(s, mpc=dataclasses.replace(s.mpc, Ts=1e-3))
    (sc,) = select_scenarios(fine, ["step_15lb"])
    with pytest.raises(ConfigError, match=r"causal limit: the LP would have 60001 × 600 .*275 MiB"):
        causal_limit(RollModel.nominal(), fine, sc, 100.0)


def test_turbulence_grid_beyond_the_run_budget_is_refused() -> None:
    """A 10-hour turbulence at dt_s = 1e-4: 3.6e8 grid points (2^29 after rounding) refused, not allocated."""
    table = {"kind": "turbulence", "duration_s": 36000.0, "mean_kmh": 8.0, "dt_s": 1e-4}
    sc = scenario_from_mapping("t", table)
    with pytest.raises(ConfigError, match=r"turbulence grid: the run would have .* samples"):
        sc.tau_w(np.array([0.0, 36000.0]), Settings())
