"""cwstab tune: resumable, shared by processes, seeded; bad input gives one line and writes nothing."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.artifacts.tune import PARETO_COLUMNS, read_pareto_csv
from cwstab.config import Settings, TuneSettings, load_settings
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.tune.evaluate import Evaluator, chatter_rms
from cwstab.tune.space import search_space
from cwstab.tune.study import pareto_front, read_trials, run_study

pytestmark = pytest.mark.slow  # optuna studies in processes: make test, not make check

TINY = TuneSettings(scenarios=("step_15lb",), ensemble_samples=16, grid_points=2, Np=(15.0, 40.0))
NOMINAL = RollModel.nominal()


def _settings(**tune: object) -> Settings:
    return dataclasses.replace(Settings(), tune=dataclasses.replace(TINY, **tune))  # type: ignore[arg-type]


def _config(path: Path, extra: str = "") -> Path:
    path.write_text(
        '[tune]\nscenarios = ["step_15lb"]\nensemble_samples = 16\ngrid_points = 2\nNp = [15, 40]\n' + extra,
        encoding="utf-8",
    )
    return path


def test_resume_continues_the_study(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    s = _settings()
    first = run_study(url, "s", NOMINAL, s, n_trials=3)
    assert len(first) == 3
    assert first[0].is_default  # the base design is the first trial
    with pytest.raises(ConfigError, match="--resume"):
        run_study(url, "s", NOMINAL, s, n_trials=5)
    more = run_study(url, "s", NOMINAL, s, n_trials=5, resume=True)
    assert len(more) == 5
    assert [t.params for t in more[:3]] == [t.params for t in first]  # the earlier trials are kept
    best_before = min(t.values[0] for t in pareto_front(first))
    assert min(t.values[0] for t in pareto_front(more)) <= best_before
    other = _settings(seed=7)
    with pytest.raises(ConfigError, match="another model or settings"):
        run_study(url, "s", NOMINAL, other, n_trials=6, resume=True)


def test_two_processes_share_one_storage(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    trials = run_study(url, "p", NOMINAL, _settings(), n_trials=8, workers=2)
    assert len(trials) >= 8
    assert {t.worker for t in trials} == {0, 1}  # both processes evaluated trials of the one study
    assert len({t.number for t in trials}) == len(trials)


def test_seeded_runs_repeat(tmp_path: Path) -> None:
    a = run_study(f"sqlite:///{tmp_path / 'a.db'}", "x", NOMINAL, _settings(), n_trials=3)  # base + 2 sampled
    b = run_study(f"sqlite:///{tmp_path / 'b.db'}", "x", NOMINAL, _settings(), n_trials=3)
    assert len({str(t.params) for t in a}) == 3  # the sampled trials differ: the seed, not a constant, repeats
    assert [t.params for t in a] == [t.params for t in b]
    assert [t.values for t in a] == [t.values for t in b]


def test_chatter_grows_with_a_faster_observer() -> None:
    from cwstab.design.bundle import design_estimation_mpc

    slow = dataclasses.replace(Settings().observer, poles=(0.8, 0.85, 0.9))
    fast = dataclasses.replace(Settings().observer, poles=(0.4, 0.45, 0.5))
    sigma = 1.7e-3
    c_slow = chatter_rms(design_estimation_mpc(NOMINAL, dataclasses.replace(Settings(), observer=slow)), sigma)
    c_fast = chatter_rms(design_estimation_mpc(NOMINAL, dataclasses.replace(Settings(), observer=fast)), sigma)
    assert 0 < c_slow < c_fast


def test_chatter_matches_a_noise_only_simulation() -> None:
    """The Lyapunov RMS equals the torque RMS of a long noise-only run of the batched engine (within 5 %)."""
    import numpy as np

    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.metrics_batch import batch_metrics
    from cwstab.simulate.batch import PlantBatch, run_batch
    from cwstab.simulate.scenarios import scenario_from_mapping

    s = Settings()
    design = design_estimation_mpc(NOMINAL, s)
    quiet = scenario_from_mapping(
        "quiet", {"kind": "torque_steps", "duration_s": 200.0, "times_s": [0.0], "torques_Nm": [0.0]}
    )
    n = 40
    plants = PlantBatch(np.full(n, NOMINAL.J), np.full(n, NOMINAL.K), np.full(n, NOMINAL.B), np.full(n, 1.0))
    res = run_batch("mpc_unconstrained", NOMINAL, s, plants, quiet, np.arange(n, dtype=np.int64), design=design)
    assert batch_metrics(res)["settling_time_s"].shape == (n,)
    tau = res.tau_cmd[200:]  # past the start-up transient
    measured = float(np.sqrt(np.mean(tau**2)))
    assert measured == pytest.approx(chatter_rms(design, float(np.deg2rad(s.noise.imu_sigma_deg))), rel=0.05)


def test_grid_widens_to_the_model_interval() -> None:
    from cwstab.tune.evaluate import tuning_grid

    g = tuning_grid(NOMINAL, 0.1, TINY, {"J": 0.08 * NOMINAL.J, "Td": 0.0})
    assert g.J[0] == pytest.approx(1 - 2.5758293 * 0.08, rel=1e-6)  # 99 % interval beyond ±10 %
    assert g.K[0] == pytest.approx(0.9)
    assert g.dTd_s[-1] == pytest.approx(0.1)
    ev = Evaluator(NOMINAL, _settings())
    assert ev.grid.n == 16


def test_cli_end_to_end_and_the_chosen_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path / "cfg.toml")
    out = tmp_path / "tune"
    argv = ["tune", "--config", str(cfg), "--storage", f"sqlite:///{tmp_path / 's.db'}", "--trials", "4"]
    code, stdout, err = run_cli([*argv, "--out", str(out), "--check-samples", "16"], capsys)
    assert code == 0, err
    assert "chosen:" in stdout
    rows = read_pareto_csv(out / "pareto.csv")
    assert rows
    assert set(rows[0]) == set(PARETO_COLUMNS)
    assert all(r["grid_unstable"] == 0 for r in rows)
    assert (out / "pareto.png").stat().st_size > 1000
    assert "## Pareto front" in (out / "tune.md").read_text(encoding="utf-8")
    chosen = load_settings(out / "chosen.toml")  # a config file as `cwstab design --config` reads it
    code, stdout, err = run_cli(["design", "--config", str(out / "chosen.toml"), "--out", str(tmp_path / "d")], capsys)
    assert code == 0, err
    doc = json.loads((tmp_path / "d" / "design.json").read_text(encoding="utf-8"))
    assert doc["settings"]["mpc"]["Np"] == chosen.mpc.Np


def _expect_error(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> str:
    code, _, err = run_cli(argv, capsys)
    assert code == 2, err
    assert err.startswith("cwstab: error: "), err
    assert err.count("\n") == 1, err
    assert needle in err, err
    return err


def test_empty_search_space(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    extra = "q_theta = [1.0]\nr_torque = []\nterminal_weight = [20]\nwind_filter_tau_s = [0.3]\npoles = []\n"
    path = tmp_path / "c.toml"
    path.write_text('[tune]\nscenarios = ["step_15lb"]\nNp = [30]\n' + extra, encoding="utf-8")
    db = tmp_path / "s.db"
    _expect_error(
        capsys,
        ["tune", "--config", str(path), "--storage", f"sqlite:///{db}", "--out", str(tmp_path / "o")],
        "search space is empty",
    )
    assert not db.exists()
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError):
        search_space(
            dataclasses.replace(
                TINY, Np=(), q_theta=(), r_torque=(), terminal_weight=(), poles=(), wind_filter_tau_s=()
            )
        )


def test_impossible_constraint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path / "c.toml", "grid_rel = 0.85\n")  # ±85 % in J, K, B: nothing stays stable
    _expect_error(
        capsys,
        [
            "tune",
            "--config",
            str(cfg),
            "--storage",
            f"sqlite:///{tmp_path / 's.db'}",
            "--trials",
            "3",
            "--out",
            str(tmp_path / "o"),
        ],
        "no trial met the constraints",
    )
    assert not (tmp_path / "o").exists()


def test_corrupt_storage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path / "c.toml")
    db = tmp_path / "s.db"
    db.write_bytes(b"this is not a database\x00" * 40)
    before = db.read_bytes()
    _expect_error(
        capsys,
        ["tune", "--config", str(cfg), "--storage", f"sqlite:///{db}", "--out", str(tmp_path / "o")],
        "not an SQLite database",
    )
    assert db.read_bytes() == before
    assert not (tmp_path / "o").exists()
    half = tmp_path / "half.db"
    half.write_bytes(b"SQLite format 3\x00" + b"\xff" * 2000)  # the header of a database, garbage after it
    _expect_error(
        capsys,
        ["tune", "--config", str(cfg), "--storage", f"sqlite:///{half}", "--out", str(tmp_path / "o")],
        str(half),
    )
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--storage", "postgresql://x/y"], "--storage"),
        (["--trials", "0"], "--trials"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    cfg = _config(tmp_path / "c.toml")
    base = ["tune", "--config", str(cfg), "--out", str(tmp_path / "o")]
    if "--storage" not in argv:
        base += ["--storage", f"sqlite:///{tmp_path / 's.db'}"]
    _expect_error(capsys, [*base, *argv], needle)
    assert not (tmp_path / "o").exists()


def test_trials_are_read_back(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'r.db'}"
    run_study(url, "r", NOMINAL, _settings(), n_trials=2)
    recs = read_trials(url, "r")
    assert len(recs) == 2
    assert set(recs[0].attrs) >= {"worst_settle_s", "chatter_Nm", "grid_worst_radius", "not_settled_frac"}


@pytest.mark.slow
def test_dask_workers_share_the_storage(tmp_path: Path) -> None:
    """--scheduler: the workers run as tasks of a real dask.distributed cluster (2 worker processes)."""
    from dask.distributed import LocalCluster

    url = f"sqlite:///{tmp_path / 'dask.db'}"
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as lc:
        trials = run_study(url, "d", NOMINAL, _settings(), n_trials=3, workers=2, scheduler=lc.scheduler_address)
    # the base trial here, then one trial per Dask task (quota 1 each): both tasks wrote to the one storage.
    # 3 trials, not 6: the same check with 3 trials fewer (13.5 -> 11.6 s CPU alone)
    assert trials[0].is_default
    assert sorted(t.worker for t in trials) == [0, 0, 1]


def test_the_wind_model_is_searched_as_a_structure(tmp_path: Path) -> None:
    """``[tune] disturbance = "both"``: trials of either wind model, the ramp ones with 4 poles and rate_tau_s."""
    from cwstab.tune.space import apply_params

    s = _settings(disturbance="both", ensemble_samples=16)
    space = {p.name: p for p in search_space(s.tune)}
    assert space["pole_4"].disturbance == "ramp"
    assert space["rate_tau_s"].log
    trials = run_study(f"sqlite:///{tmp_path / 'w.db'}", "w", NOMINAL, s, n_trials=14)
    kinds = {str(t.params["disturbance"]) for t in trials if "disturbance" in t.params}
    assert kinds == {"constant", "ramp"}
    for t in trials:
        if t.params.get("disturbance") == "ramp":
            assert "pole_4" in t.params
            assert "rate_tau_s" in t.params
            obs = apply_params(s, t.params).observer
            assert obs.disturbance == "ramp"
            assert len(obs.poles) == 4
        else:
            assert "pole_4" not in t.params
    with pytest.raises(ConfigError, match=r"tune\.disturbance"):
        TuneSettings(disturbance="cubic")


def test_noise_seeds_score_the_worst_realisation() -> None:
    """The objective is the worst over the seeds: equal to the max of single-seed runs (seed 1 is the worst here)."""
    scen = ("step_15lb", "square_gust_15lb")
    one = Evaluator(NOMINAL, _settings(ensemble_samples=0, scenarios=scen))
    three = Evaluator(NOMINAL, _settings(ensemble_samples=0, scenarios=scen, noise_seeds=3))
    e3 = three.evaluate(three.settings)
    singles = [
        one.evaluate(dataclasses.replace(one.settings, noise=dataclasses.replace(one.settings.noise, seed=k)))
        for k in range(3)
    ]
    for name in scen:
        assert e3.settle_s[name] == max(e.settle_s[name] for e in singles)
    assert e3.worst_settle_s > singles[0].worst_settle_s  # seed 0 alone is not the worst case
    with pytest.raises(ConfigError, match=r"tune\.noise_seeds"):
        TuneSettings(noise_seeds=0)
