"""cwstab sweep: ensembles, turbulence, outputs, reruns through cwstab compare, bad input."""

from __future__ import annotations

import dataclasses
import math
import socket
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from cli_helpers import run_cli

from cwstab.artifacts.model_toml import Covariance, model_file_from_doc
from cwstab.artifacts.sweep import read_sweep
from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.errors import ConfigError, ModelError
from cwstab.model import RollModel
from cwstab.simulate.batch import PlantBatch, run_batch
from cwstab.simulate.closed_loop import simulate
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import scenario_from_mapping
from cwstab.simulate.turbulence import (
    BatchTurbulence,
    discretise,
    dryden_state_space,
    gust_realisations,
)
from cwstab.sweep.ensemble import PARAMS, build_ensemble, parse_distribution
from cwstab.sweep.outputs import write_sweep_outputs
from cwstab.sweep.run import run_sweep, wilson
from cwstab.sweep.spec import build_spec, sweep, with_sweep

NOMINAL = RollModel.nominal()


def sweep_spread(doc: dict[str, object], source: str) -> Covariance | None:
    """What a sweep draws from a model.toml holding ``doc`` and the nominal [model] (with a motor lag Tm)."""
    model = {"J": NOMINAL.J, "K": NOMINAL.K, "B": NOMINAL.B, "Td": NOMINAL.delay, "Tm": 0.05}
    return model_file_from_doc({"model": model, **doc}, source).spread(PARAMS)


SHORT = {
    "step_short": {"kind": "weight_steps", "duration_s": 15.0, "times_s": [2.0], "weights_lb": [30.0]},
    "turb_short": {"kind": "turbulence", "duration_s": 15.0, "mean_kmh": 10.0, "start_s": 2.0},
}
COV_DOC = {
    "covariance": {
        "names": ["J", "K", "B", "Td"],
        "matrix": [
            [300.0**2, 0.5 * 300 * 900, 0, 0],
            [0.5 * 300 * 900, 900.0**2, 0, 0],
            [0, 0, 200.0**2, 0],
            [0, 0, 0, 0.03**2],
        ],
    }
}


def test_turbulence_has_the_dryden_variance_and_is_the_same_in_batch() -> None:
    A, B, C = dryden_state_space(2.0, 60.0, 3.0)
    _, _, Lp = discretise(A, B, 0.01)
    assert C @ (Lp @ Lp.T) @ C == pytest.approx(4.0, rel=1e-9)  # σ² exactly, stationary from t = 0
    sc = scenario_from_mapping("t", {"kind": "turbulence", "duration_s": 30.0, "mean_kmh": 8.0, "sigma_kmh": 3.0})
    g = gust_realisations(sc.disturbance, list(range(400)), 300)  # type: ignore[arg-type]
    assert np.std(g[0]) == pytest.approx(3.0 / 3.6, rel=0.12)  # x(0) from the stationary covariance
    s = Settings()
    t = np.linspace(0.0, 30.0, 301)
    bt = BatchTurbulence(sc.disturbance, [5, 9], s, 30.0)  # type: ignore[arg-type]
    single = sc.disturbance.with_seed(9).torque(t, s)  # type: ignore[union-attr]
    assert np.array_equal(bt(t)[:, 1], single)
    assert np.all(single[t < 10.0] == 0.0)


def test_turbulence_batch_run_equals_the_single_run() -> None:
    s = Settings()
    sc = scenario_from_mapping("turb_short", SHORT["turb_short"])
    plants = PlantBatch(np.array([6000.0, 7000.0]), np.full(2, 25489.0), np.full(2, 3000.0), np.array([1.0, 1.07]))
    seeds, tseeds = np.array([3, 4]), [11, 12]
    br = run_batch(
        "mpc_unconstrained", NOMINAL, s, plants, sc, seeds, tau_w=BatchTurbulence(sc.disturbance, tseeds, s, 16.0)
    )  # type: ignore[arg-type]
    for i in range(2):
        ctrl = build_controllers(NOMINAL, s, ["mpc_unconstrained"])["mpc_unconstrained"]
        sc_i = dataclasses.replace(sc, disturbance=sc.disturbance.with_seed(tseeds[i]))  # type: ignore[union-attr]
        res = simulate(
            ctrl, SimplePlant(plants.model(i), 0.1, 800.0, ImuNoise(np.deg2rad(0.1), int(seeds[i]))), sc_i, s
        )
        assert np.max(np.abs(br.theta[:, i] - res.theta)) <= 1e-9 * np.max(np.abs(res.theta))


def test_ensemble_from_the_covariance_and_the_stderr_fallback() -> None:
    cov = sweep_spread(COV_DOC, "model.toml")
    assert cov is not None
    assert cov.origin == "covariance"
    ens = build_ensemble(NOMINAL, with_sweep(Settings(), samples=4000, seed=7).sweep, cov)
    X = np.column_stack([ens.J, ens.K, ens.B, ens.Td])
    assert np.allclose(X.mean(axis=0), [NOMINAL.J, NOMINAL.K, NOMINAL.B, NOMINAL.Td], rtol=0.01)
    emp = np.cov(X.T)
    assert emp[0, 1] / math.sqrt(emp[0, 0] * emp[1, 1]) == pytest.approx(0.5, abs=0.05)
    assert math.sqrt(emp[3, 3]) == pytest.approx(0.03, rel=0.05)
    diag = sweep_spread({"stderr": {"J": 100.0, "K": 50.0}}, "m")
    assert diag is not None
    assert diag.origin == "stderr"
    assert diag.names == ("J", "K")
    ens2 = build_ensemble(NOMINAL, with_sweep(Settings(), samples=50).sweep, diag)
    assert np.all(ens2.B == NOMINAL.B)
    assert np.std(ens2.J) > 0
    # a stated distribution replaces the source for that parameter
    ens3 = build_ensemble(NOMINAL, with_sweep(Settings(), samples=200, Td="uniform(0.5, 0.6)").sweep, diag)
    assert ens3.Td.min() >= 0.5
    assert ens3.Td.max() <= 0.6
    assert parse_distribution("x", "lognormal(3000, 0.1)").kind == "lognormal"
    assert wilson(0, 100)[1] == pytest.approx(0.037, abs=1e-3)


def test_rows_do_not_depend_on_chunking() -> None:
    s = with_sweep(
        Settings(scenarios=SHORT),
        samples=6,
        source="nominal",
        J="normal(6374.5, 500)",
        scenarios=("step_short",),
        controllers=("pid", "mpc_unconstrained"),
    )
    spec = build_spec(NOMINAL, s)
    a = run_sweep(spec, chunk_size=2, workers=1)
    b = run_sweep(spec, chunk_size=6, workers=1)
    assert np.array_equal(a.columns["peak_tip_m"], b.columns["peak_tip_m"])
    assert np.array_equal(a.columns["settling_time_s"], b.columns["settling_time_s"])


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("sweep")
    model = d / "model.toml"
    model.write_text(
        "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n"
        '[covariance]\nnames = ["J", "B", "Td"]\n'
        "matrix = [[90000.0, 0.0, 0.0], [0.0, 40000.0, 0.0], [0.0, 0.0, 0.0025]]\n",
        encoding="utf-8",
    )
    s = with_sweep(
        Settings(scenarios=SHORT),
        samples=6,
        chunk_size=3,
        workers=1,
        scenarios=("step_short", "turb_short"),
        controllers=("pid", "mpc_constrained"),
    )
    result = sweep(NOMINAL, s, model)
    write_sweep_outputs(result, d / "out")
    return d / "out", model


def test_outputs_are_a_complete_set(small_sweep: tuple[Path, Path]) -> None:
    out, _ = small_sweep
    data = read_sweep(out)
    t = data.table
    assert len(t) == 6 * 2 * 2
    for col in (
        "sample",
        "scenario",
        "controller",
        "J",
        "K",
        "B",
        "Td",
        "noise_seed",
        "turb_seed",
        "settling_time_s",
        "peak_tip_m",
        "iae_m_s",
        "rms_tip_m",
        "max_torque_Nm",
        "saturated_frac",
        "qp_fallbacks",
        "rejected_samples",
        "sensor_failures",
        "torque_rms_Nm",
        "unstable",
        "radius",
        "rerun_toml",
    ):
        assert col in t.columns, col
    assert t["J"].std() > 0
    assert (t["K"] == 25489.0).all()
    assert len(data.summary) == 4
    assert data.meta["covariance_origin"] == "covariance"
    md = (out / "sweep.md").read_text()
    for f in ("cdf_settle_step_short.png", "settle_vs_params_turb_short.png", "worst_step_short.png"):
        assert (out / f).stat().st_size > 1000
        assert f in md
    assert len(list((out / "worst").glob("*.toml"))) == 4
    assert not list(out.glob(".cwstab-stage-*"))


def test_a_row_reruns_with_cwstab_compare(
    small_sweep: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, _model = small_sweep
    t = read_sweep(out).table
    row = t[(t.scenario == "turb_short") & (t.controller == "mpc_constrained")].iloc[4]
    f = tmp_path / "rerun.toml"
    f.write_text(row.rerun_toml, encoding="utf-8")
    cmd = row.rerun_toml.splitlines()[0].lstrip("# ").split()
    assert cmd[:2] == ["cwstab", "compare"]
    assert "--plant-model" in cmd
    argv = [a.replace("rerun.toml", str(f)) for a in cmd[1:]] + ["--out", str(tmp_path / "c")]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    m = pd.read_csv(tmp_path / "c" / "metrics.csv").iloc[0]
    for c in ("peak_tip_m", "iae_m_s", "rms_tip_m", "max_torque_Nm", "saturated_frac"):
        assert float(m[c]) == pytest.approx(float(row[c]), rel=1e-5), c
    assert (math.isinf(float(m.settling_time_s)) and math.isinf(row.settling_time_s)) or float(
        m.settling_time_s
    ) == pytest.approx(row.settling_time_s, rel=1e-5)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("extra", "config", "model", "expect"),
    [
        (["--samples", "-3"], "", None, "--samples"),
        ([], '[sweep]\nJ = "weibull(1, 2)"\n', None, "sweep.J: unknown distribution 'weibull'"),
        ([], '[sweep]\nK = "normal(1)"\n', None, "sweep.K: expected"),
        (
            [],
            "",
            (
                '[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n[covariance]\nnames = ["J", "K"]\n'
                "matrix = [[1.0, 2.0], [2.0, 1.0]]\n"
            ),
            "positive semidefinite",
        ),
        ([], "", "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n", "sweep.source: 'covariance' needs"),
        (["--scheduler", "tcp://127.0.0.1:PORT", "--source", "nominal"], "", None, "cannot connect"),
        (["--scheduler", "localhost:1", "--source", "nominal"], "", None, "expected an address like tcp://"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], config: str, model: str | None, expect: str
) -> None:
    argv = ["sweep", "--out", str(tmp_path / "out"), "--samples", "4"]
    if config:
        (tmp_path / "c.toml").write_text(config, encoding="utf-8")
        argv += ["--config", str(tmp_path / "c.toml")]
    if model:
        (tmp_path / "m.toml").write_text(model, encoding="utf-8")
        argv += ["--model", str(tmp_path / "m.toml")]
    elif "--source" not in extra and not config.startswith("[sweep]\nJ"):
        argv += ["--source", "nominal"]
    argv += [a.replace("PORT", str(_free_port())) for a in extra]
    t0 = time.monotonic()
    code, _, err = run_cli(argv, capsys)
    assert time.monotonic() - t0 < 15
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: ")
    assert expect in lines[0], err
    assert not (tmp_path / "out").exists()


def test_library_errors_derive_from_cwstab_error() -> None:
    with pytest.raises(ConfigError, match=r"sweep\.samples"):
        with_sweep(Settings(), samples=0)
    with pytest.raises(ModelError, match=r"positive semidefinite"):
        sweep_spread({"covariance": {"names": ["J"], "matrix": [[-1.0]]}}, "m")


def test_report_robustness_section(small_sweep: tuple[Path, Path], tmp_path: Path) -> None:
    from cwstab.report.robustness import robustness_section

    out, _ = small_sweep
    md = robustness_section(out, tmp_path)
    assert md.startswith("## Robustness (Monte Carlo sweep)")
    assert "mpc_constrained: unstable on" in md
    assert (tmp_path / "figures" / "sweep_cdf_settle_step_short.png").is_file()
    assert "figures/sweep_cdf_settle_turb_short.png" in md


def test_motors_plant_with_its_spread_reruns_the_same() -> None:
    """The motors plant: a per-sample loop on MotorPlant with the sample's [motors]; the rerun file carries them."""
    import tomllib

    from cwstab.config import settings_from_mapping
    from cwstab.controllers.factory import build_controllers
    from cwstab.metrics import compute_metrics
    from cwstab.model import model_from_mapping
    from cwstab.simulate.closed_loop import make_plant
    from cwstab.simulate.scenarios import select_scenarios

    base = dataclasses.replace(Settings(scenarios=SHORT), sim=dataclasses.replace(Settings().sim, plant="motors"))
    s = with_sweep(
        base,
        samples=2,
        workers=1,
        motor_spread=0.05,
        source="nominal",
        scenarios=("step_short",),
        controllers=("mpc_unconstrained",),
    )
    res = sweep(NOMINAL, s)
    t = res.table
    assert t["motors_thrust_coeff"].nunique() == 2
    assert np.isnan(t["radius"]).all()
    assert np.isnan(res.summary["unstable_frac"]).all()
    doc = tomllib.loads(t.rerun_toml.iloc[1])
    rs = settings_from_mapping(doc)
    assert rs.sim.plant == "motors"
    assert rs.motors.thrust_coeff == pytest.approx(float(t["motors_thrust_coeff"].iloc[1]))
    ctrl = build_controllers(NOMINAL, rs, ["mpc_unconstrained"])["mpc_unconstrained"]
    sc = select_scenarios(rs, ["step_short"])[0]
    m = compute_metrics(simulate(ctrl, make_plant(model_from_mapping(doc["model"], "r"), rs, 0.1), sc, rs))
    assert m.peak_tip_m == pytest.approx(float(t.peak_tip_m.iloc[1]), rel=1e-12)


@pytest.mark.slow
def test_cwstab_report_with_a_sweep_has_the_section_in_md_and_pdf(
    small_sweep: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pypdf import PdfReader
    from test_report import MODEL_TOML, write_compare_dir

    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.design.review import review_design

    out, _ = small_sweep
    (tmp_path / "model.toml").write_text(MODEL_TOML)
    s = Settings()
    review = review_design(design_estimation_mpc(RollModel.nominal(), s), s)
    (tmp_path / "design").mkdir()
    doc = {"settings_digest": s.digest(), "content_hash": "feedbeef", "review": review.to_dict()}
    (tmp_path / "design" / "design.json").write_text(__import__("json").dumps(doc))
    write_compare_dir(tmp_path / "compare")
    argv = ["report", "--model", str(tmp_path / "model.toml"), "--design", str(tmp_path / "design")]
    argv += ["--compare", str(tmp_path / "compare"), "--sweep", str(out), "--out", str(tmp_path / "r")]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    md = (tmp_path / "r" / "report.md").read_text()
    assert "## Robustness (Monte Carlo sweep)" in md
    assert (tmp_path / "r" / "figures" / "sweep_cdf_settle_turb_short.png").is_file()
    text = "\n".join(p.extract_text() for p in PdfReader(tmp_path / "r" / "report.pdf").pages)
    assert "Robustness (Monte Carlo sweep)" in text
    assert "mpc_constrained: unstable on" in text


@pytest.mark.parametrize(
    ("name", "wind"),
    [("pid", "constant"), ("pid_ff", "constant"), ("mpc_unconstrained", "constant"), ("pid_ff", "ramp"),
     ("mpc_unconstrained", "ramp")],
)  # fmt: skip
def test_the_linear_loop_is_the_noise_free_simulation(name: str, wind: str) -> None:
    """The stability verdict's loop matrix reproduces the batched simulation (no noise, no saturation)."""
    from cwstab.config import ObserverSettings
    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.design.loop import discretize_batch
    from cwstab.simulate.scenarios import select_scenarios
    from cwstab.sweep.stability import loop_matrices_of

    s = dataclasses.replace(Settings(), noise=dataclasses.replace(Settings().noise, imu_sigma_deg=0.0))
    if wind == "ramp":
        s = dataclasses.replace(s, observer=ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85)))
    design = design_estimation_mpc(NOMINAL, s)
    plants = PlantBatch(np.array([7000.0]), np.array([23000.0]), np.array([3000.0]), np.array([1.23]))
    sc = select_scenarios(s, ["step_15lb"])[0]
    br = run_batch(name, NOMINAL, s, plants, sc, np.zeros(1, dtype=np.int64))
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, 0.1)
    M = loop_matrices_of(name, design, s, plants)[0]
    E = np.zeros(M.shape[0])
    E[:2] = dp.Bw[0]
    x = np.zeros(M.shape[0])
    tw = sc.tau_w(br.t, s)
    theta = []
    for k in range(br.t.size):
        theta.append(x[0])
        x = M @ x + E * tw[k]
    assert np.max(np.abs(np.array(theta) - br.theta[:, 0])) <= 1e-12 * np.max(np.abs(br.theta))


def test_a_fitted_motor_lag_in_the_covariance_is_marginalised_out() -> None:
    # identify appends Tm to [covariance] when it fits a motor lag; the sweep spreads J, K, B, Td only
    doc = {
        "covariance": {
            "names": ["J", "K", "Tm"],
            "matrix": [[4.0, 1.0, 0.01], [1.0, 9.0, 0.002], [0.01, 0.002, 1e-4]],
        }
    }
    cov = sweep_spread(doc, "model.toml")
    assert cov is not None
    assert cov.names == ("J", "K")
    np.testing.assert_array_equal(cov.matrix, [[4.0, 1.0], [1.0, 9.0]])
    with pytest.raises(ModelError, match="Tm"):
        sweep_spread({"covariance": {"names": ["J", "Tq"], "matrix": [[1.0, 0], [0, 1.0]]}}, "m")
