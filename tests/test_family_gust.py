"""The gust wind-torque structure (``[observer] disturbance = "gust"``): its folder alone, through the house.

τw = τ̄ + τg, τ̄ constant, τg(k+1) = φ τg (observer coordinates (θ, θ', τw, τg)): its rows, its observability,
its setting ``gust_tau_s`` (declared with its registry line only), design.json, the review, the single run against
the batched engine, the exported C against Python (host gcc), the sweep and the tuner.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cwstab.artifacts.design_json import design_from_json, design_to_json
from cwstab.config import ObserverSettings, Settings, load_settings, settings_from_mapping
from cwstab.config.scale import SCALED_KEYS
from cwstab.controllers.mpc import BatchMPC, EstimationMPC
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.defaults import apply_defaults, resolve_defaults
from cwstab.design.review import review_design
from cwstab.design.review_text import summary_lines
from cwstab.errors import ConfigError, ExportError
from cwstab.estimators.gust import observability_margin
from cwstab.estimators.registry import structure, structure_of
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios

NOMINAL = RollModel.nominal()
GUST = ObserverSettings(disturbance="gust", poles=(0.65, 0.7, 0.75, 0.8))
SETTINGS = dataclasses.replace(Settings(), observer=GUST)


def _design(settings: Settings = SETTINGS, model: RollModel = NOMINAL):  # type: ignore[no-untyped-def]
    return design_estimation_mpc(model, settings)


def test_rows_horizon_and_recognition() -> None:
    """A_w = [[1, −(1−φ)], [0, φ]]; the prediction's torque rows are τw − (1 − φʲ) τg; told apart from the ramp."""
    dm = NOMINAL.discretize(0.1)
    obs = GUST.updated(gust_tau_s=0.8)
    aug = structure("gust").augment(dm, obs)
    phi = math.exp(-0.1 / 0.8)
    np.testing.assert_array_equal(aug.A[2:, 2:], [[1.0, -(1.0 - phi)], [0.0, phi]])
    rows = structure("gust").horizon(aug, 40)
    assert rows is not None
    np.testing.assert_allclose(rows[:, 0], phi ** np.arange(40) - 1.0, rtol=0, atol=1e-14)
    assert structure_of(aug) is structure("gust")
    ramp = structure("ramp").augment(dm, ObserverSettings(disturbance="ramp"))
    assert structure_of(ramp) is structure("ramp")
    # the mean and the gust are told apart only through the decay: the margin vanishes as φ → 1
    slow = structure("gust").augment(dm, GUST.updated(gust_tau_s=1e6))
    assert observability_margin(aug) > 1e-4
    assert observability_margin(slow) < 1e-3 * observability_margin(aug)


def test_the_setting_is_declared_by_the_registry_line_alone(tmp_path: Path) -> None:
    """``[observer] gust_tau_s``: loaded, range-checked, scaled with the plant (2 T), dumped back to the file."""
    s = settings_from_mapping({"observer": {"disturbance": "gust", "gust_tau_s": 0.5}})
    assert s.observer.param("gust_tau_s") == 0.5
    assert s.to_dict()["observer"]["gust_tau_s"] == 0.5
    assert settings_from_mapping(s.to_dict()) == s
    assert ObserverSettings().param("gust_tau_s") == 1.0  # the wing's default: 2 T, T = 0.5 s
    with pytest.raises(ConfigError, match=r"observer\.gust_tau_s"):
        settings_from_mapping({"observer": {"gust_tau_s": 0.0}})
    with pytest.raises(ConfigError, match=r"observer\.gust_tau: unknown setting"):
        settings_from_mapping({"observer": {"gust_tau": 1.0}})
    assert "observer.gust_tau_s" in SCALED_KEYS
    slow = dataclasses.replace(NOMINAL, J=4.0 * NOMINAL.J)  # twice the time scale
    rule = {d.key: d for d in resolve_defaults(slow, 800.0, math.radians(0.1))[1]}["observer.gust_tau_s"]
    assert rule.rule.startswith("2 T")
    scaled = dataclasses.replace(SETTINGS, scaled=("observer.gust_tau_s",))
    assert apply_defaults(slow, scaled).observer.param("gust_tau_s") == pytest.approx(rule.value)
    # another structure's design neither scales nor stores it (its settings and digest are those of before)
    assert "gust_tau_s" not in apply_defaults(slow, load_settings(None)).to_dict()["observer"]
    assert rule.value == pytest.approx(2.0 * ObserverSettings().param("gust_tau_s"))


def test_design_is_observable_well_conditioned_and_round_trips() -> None:
    """Pole placement and Kalman: finite gains, the requested / a stable spectrum; design.json writes and reads it."""
    d = _design()
    assert d.aug.n == 4
    assert d.mpc.gamma_wind is not None
    assert d.mpc.gamma_wind.shape == (d.mpc.Np, 1)
    np.testing.assert_allclose(np.sort(np.abs(d.observer.error_eigenvalues)), [0.65, 0.7, 0.75, 0.8], atol=1e-9)
    O = d.aug.observability_matrix() / np.linalg.norm(d.aug.observability_matrix(), axis=0)
    assert np.linalg.cond(O) < 1e3  # the column-scaled observability matrix (50 measured): far from singular
    assert np.all(np.isfinite(d.observer.L))
    kal = dataclasses.replace(GUST, method="kalman", Q=(1e-4, 0.15, 3e8, 3e8))
    dk = _design(dataclasses.replace(SETTINGS, observer=kal))
    assert dk.observer.P is not None
    assert np.all(np.isfinite(dk.observer.L))
    assert np.max(np.abs(dk.observer.error_eigenvalues)) < 1.0
    sd = np.sqrt(np.diag(dk.observer.P))
    assert np.linalg.cond(dk.observer.P / np.outer(sd, sd)) < 100.0  # the error correlations: 19 measured
    review = review_design(d, SETTINGS)
    doc = design_to_json(d, review, SETTINGS, "nominal")
    assert doc["observer"]["gust_tau_s"]["value"] == 1.0
    assert doc["observer"]["gust_phi"]["value"] == d.aug.A[3, 3]
    loaded = design_from_json(doc)
    assert loaded.design.mpc.gamma_wind is not None
    np.testing.assert_array_equal(loaded.design.mpc.gamma_wind, d.mpc.gamma_wind)
    assert loaded.design.fingerprint() == d.fingerprint()
    doc["observer"]["gust_phi"]["value"] = 0.5
    with pytest.raises(ExportError, match=r"observer\.gust_phi: 0\.5, but augmented\.A_a\[3\]\[3\]"):
        design_from_json(doc)


def test_review_eigenvalues_margins_grid() -> None:
    """The design review runs on it (nominal loop stable, margins, the robustness grid) and names its setting."""
    d = _design()
    r = review_design(d, SETTINGS)
    assert r.stable
    assert len(r.observer_eigenvalues) == 4
    assert r.gain_margin_up > 1.0
    assert r.delay_margin_s > 0.0
    assert r.grid.radius.size > 100
    assert np.all(np.isfinite(r.grid.radius))
    assert r.disturbance == "gust"
    text = "\n".join(summary_lines(r))
    assert "gust wind model, 4 states, gust decay 1 s" in text


def test_single_run_and_batched_engine_agree() -> None:
    """Both MPCs: the batch row is the single run to 1e-9 τmax, through the compare's closed loop."""
    d = _design()
    sc = next(s for s in select_scenarios(SETTINGS) if s.name == "cosine_gust")
    for constrained in (False, True):
        from cwstab.controllers.mpc.qp_daqp import DaqpQP

        ctrl = EstimationMPC(d, DaqpQP(d.qp) if constrained else None)
        r = simulate(ctrl, make_plant(NOMINAL, SETTINGS, d.Ts), sc, SETTINGS)
        batch = BatchMPC(d, 1, constrained=constrained)
        tau = np.array([batch.step(np.array([y]))[0] for y in r.theta_meas])
        assert np.max(np.abs(tau - r.tau_cmd)) <= 1e-9 * d.tau_max
        assert np.all(np.abs(r.tau_cmd) <= d.tau_max)


@pytest.mark.c
@pytest.mark.slow
def test_c_export_matches_python(tmp_path: Path, daqp_src: Path) -> None:
    """The exported C (host gcc) on the wing's cosine gust: float64 within 1e-9 τmax, float32 within 1e-3 τmax."""
    from cwstab.controllers.mpc.qp_daqp import DaqpQP
    from cwstab.export.c_build import CController, compile_shared
    from cwstab.export.c_controller import write_controller_sources
    from cwstab.export.c_header import HEADER_NAME, render_gains_header

    d = _design()
    sc = next(s for s in select_scenarios(SETTINGS) if s.name == "cosine_gust")
    for constrained in (False, True):
        ctrl = EstimationMPC(d, DaqpQP(d.qp) if constrained else None)
        r = simulate(ctrl, make_plant(NOMINAL, SETTINGS, d.Ts), sc, SETTINGS)
        for double, tol in ((True, 1e-9), (False, 1e-3)):
            out = tmp_path / f"{constrained}-{double}"
            out.mkdir()
            header = render_gains_header(d, "test-digest", double=double)
            assert "gust wind model (gust decay phi = " in header
            (out / HEADER_NAME).write_text(header)
            write_controller_sources(out, double=double)
            c = CController(compile_shared(out, daqp_src, double=double, constrained=constrained))
            try:
                tau_c = np.array([c.step(float(y)) for y in r.theta_meas])
            finally:
                c.close()
            assert np.max(np.abs(tau_c - r.tau_cmd)) <= tol * d.tau_max, (constrained, double)


def test_sweep_runs_it() -> None:
    """The sweep's batched engine: a few plants around the wing, both MPCs, no NaN."""
    from cwstab.sweep.run import run_sweep
    from cwstab.sweep.spec import build_spec, with_sweep

    short = {"step_short": {"kind": "weight_steps", "duration_s": 15.0, "times_s": [2.0], "weights_lb": [30.0]}}
    s = with_sweep(
        dataclasses.replace(SETTINGS, scenarios=short),
        samples=4,
        source="nominal",
        J="normal(6374.5, 300)",
        scenarios=("step_short",),
        controllers=("mpc_unconstrained", "mpc_constrained"),
    )
    run = run_sweep(build_spec(NOMINAL, s), workers=1)
    peak = np.asarray(run.columns["peak_tip_m"], dtype=float)
    assert peak.size == 8
    assert np.all(np.isfinite(peak))


def test_tuner_runs_it(tmp_path: Path) -> None:
    """``[tune] disturbance = "gust"``: the study's trials design and evaluate the gust structure."""
    from cwstab.config import TuneSettings
    from cwstab.tune.study import run_study

    tune = TuneSettings(scenarios=("step_15lb",), ensemble_samples=8, grid_points=2, Np=(15.0, 40.0))
    s = dataclasses.replace(SETTINGS, tune=dataclasses.replace(tune, disturbance="gust", observer="place"))
    trials = run_study(f"sqlite:///{tmp_path / 'g.db'}", "g", NOMINAL, s, n_trials=2)
    assert len(trials) == 2
    assert all(math.isfinite(t.values[0]) for t in trials)
