"""The DAQP iteration bound samples the sweep ensemble's states when one is present (issue 13, item 3).

A small ensemble (the [stderr] of a model file, 12 plants, one sweep scenario) runs on the batched
engine; its states are counted as their own source next to the scenarios and the box, the cap
still covers the worst count, and a model without a covariance has no ensemble source (with why).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.model import RollModel
from cwstab.steps.target import ensemble_spec
from cwstab.verify.qp_bound import EnsembleSpec, cold_iterations, ensemble_states, iteration_bound

MODEL = """\
[model]
J = 6379.57
K = 25503.3
B = 3019.33
Td = 1.0015

[stderr]
J = 300.0
K = 2000.0
B = 300.0
Td = 0.02
"""


def _settings() -> Settings:
    s = Settings()
    return replace(s, sweep=replace(s.sweep, samples=12, scenarios=("step_30lb",)))


def test_ensemble_states_are_a_separate_source_and_within_the_cap(tmp_path: Path) -> None:
    model_path = tmp_path / "model.toml"
    model_path.write_text(MODEL)
    s = _settings()
    design = design_estimation_mpc(RollModel(6379.57, 25503.3, 3019.33, 1.0015), s)
    spec = ensemble_spec(design, s, model_path)
    assert isinstance(spec, EnsembleSpec)
    b = iteration_bound(design, s, ensemble=spec, n_box=5_000, max_ensemble=4_000)
    print(f"\n{b}")
    ens = b.source("ensemble")
    assert ens is not None
    assert b.source("scenarios") is not None
    assert b.source("box") is not None
    assert ens.n_states == 4_000  # 12 plants × 601 steps met, 4 000 of them solved
    assert "12 plants of the sweep ensemble" in ens.note
    assert "step_30lb" in ens.note
    assert ens.worst >= 1
    assert ens.failures == 0
    assert b.n_states == sum(c.n_states for c in b.sources)
    assert b.worst == max(c.worst for c in b.sources)
    assert b.cap_ok, f"cap {b.cap} vs worst {b.worst}"
    d = b.to_dict()
    assert [x["name"] for x in d["sources"]] == ["scenarios", "ensemble", "box"]  # type: ignore[union-attr,index]


def test_ensemble_rows_reproduce_the_batched_plants_spread(tmp_path: Path) -> None:
    """Different plants give different states: the ensemble is not the nominal loop repeated."""
    model_path = tmp_path / "model.toml"
    model_path.write_text(MODEL)
    s = _settings()
    design = design_estimation_mpc(RollModel(6379.57, 25503.3, 3019.33, 1.0015), s)
    spec = ensemble_spec(design, s, model_path, n_plants=4)
    assert isinstance(spec, EnsembleSpec)
    e = ensemble_states(design, s, spec, max_states=10**6)
    per_plant = e.states.reshape(-1, 4, e.states.shape[1])  # time-major: (steps, plants, z)
    assert per_plant.shape[0] == e.n_met // 4
    assert np.ptp(per_plant[-1, :, 0]) > 0  # final roll estimates differ between plants
    its, failed = cold_iterations(design, e.states)
    assert failed == 0
    assert its.max() >= 1


def test_no_ensemble_without_a_covariance() -> None:
    s = _settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    e = ensemble_spec(design, s, None)
    assert isinstance(e, str)
    assert "no sweep ensemble" in e
    b = iteration_bound(design, s, ensemble=e, n_box=1_000)
    ens = b.source("ensemble")
    assert ens is not None
    assert ens.n_states == 0
    assert "no sweep ensemble" in ens.note


def test_ramp_wind_model_states_carry_the_rate(tmp_path: Path) -> None:
    """With the ramp wind model F has a rate term: the sampled rows carry it (each row is checked against F)."""
    model_path = tmp_path / "model.toml"
    model_path.write_text(MODEL)
    s = _settings()
    s = replace(s, observer=replace(s.observer, disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85)))
    design = design_estimation_mpc(RollModel(6379.57, 25503.3, 3019.33, 1.0015), s)
    assert design.mpc.gamma_rate is not None
    spec = ensemble_spec(design, s, model_path)
    b = iteration_bound(design, s, ensemble=spec, n_box=2_000, max_ensemble=2_000)
    sc = b.source("scenarios")
    assert sc is not None
    assert sc.n_states > 1000
    assert b.failures == 0
    assert b.cap_ok
    ens = b.source("ensemble")
    assert ens is not None
    assert ens.n_states > 0  # the batched engine runs the ramp: its rows are checked against the controller's F
