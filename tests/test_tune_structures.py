"""Issue 18: the tuner asks each wind-torque structure's spec what to search (cwstab/tune/space.py, docs/tune.md)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import optuna
import pytest

from cwstab.config import Settings, TuneSettings
from cwstab.errors import ConfigError
from cwstab.estimators import registry as structures
from cwstab.estimators.spec import DisturbanceStructure, WindState
from cwstab.model import RollModel
from cwstab.registry import Choice
from cwstab.registry import Param as Declared
from cwstab.tune.space import Param, apply_params, default_params, search_space, suggest
from cwstab.tune.study import run_study

TINY = TuneSettings(scenarios=("step_15lb",), ensemble_samples=16, grid_points=2, Np=(15.0, 40.0))
"""The fast tune tests' sizes (tests/test_tune.py): one scenario, 16 ensemble plants, a 2-point grid."""


def _draw(
    tune: TuneSettings, n: int, obs: Settings | None = None
) -> tuple[tuple[Param, ...], list[dict[str, float | str]]]:
    """The space of ``tune`` and ``n`` trials' parameters from a seeded random sampler (a real optuna study)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = search_space(tune, None if obs is None else obs.observer)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    out = []
    for _ in range(n):
        trial = study.ask()
        out.append(suggest(trial, space, tune))
        study.tell(trial, 0.0)
    return space, out


def _within(params: dict[str, float | str], space: tuple[Param, ...]) -> None:
    by_name = {p.name: p for p in space}
    for k, v in params.items():
        if k in by_name:
            assert by_name[k].low <= float(v) <= by_name[k].high, (k, v)


def test_a_gust_study_searches_its_pole_q_and_decay() -> None:
    """``disturbance = "gust"``: pole_4, kalman_q_gust (over kalman_q_tau's range: its state is a torque, N·m) and
    gust_tau_s over [v/3, 3v] of the design's value, clipped to the declared range; no ramp parameter."""
    tune = dataclasses.replace(TINY, disturbance="gust", observer="both")
    base = dataclasses.replace(Settings(), tune=tune)
    base = dataclasses.replace(base, observer=base.observer.updated(gust_tau_s=0.6))
    space, trials = _draw(tune, 12, base)
    by_name = {p.name: p for p in space}
    assert "rate_tau_s" not in by_name
    assert "kalman_q_rate" not in by_name
    assert (by_name["pole_4"].low, by_name["pole_4"].high, by_name["pole_4"].structures) == (0.3, 0.95, ("gust",))
    q = by_name["kalman_q_gust"]
    assert (q.low, q.high, q.log, q.observer) == (*tune.kalman_q_tau, True, "kalman")
    g = by_name["gust_tau_s"]
    assert (g.low, g.high, g.log) == (pytest.approx(0.2), pytest.approx(1.8), True)
    for p in trials:
        _within(p, space)
        obs = apply_params(base, p).observer
        assert obs.disturbance == "gust"
        assert obs.param("gust_tau_s") == p["gust_tau_s"]
        if p["observer"] == "place":
            assert "pole_4" in p
            assert "kalman_q_gust" not in p
            assert len(obs.poles) == 4
            assert obs.poles[3] == p["pole_4"]
        else:
            assert "kalman_q_gust" in p
            assert "pole_4" not in p
            assert len(obs.Q) == 4
            assert obs.Q[3] == p["kalman_q_gust"]
    assert {p["observer"] for p in trials} == {"place", "kalman"}
    first = default_params(base, space, tune)  # the base design, enqueued first: its own gust_tau_s
    assert first["gust_tau_s"] == 0.6


def test_the_declared_range_clips_a_structure_setting() -> None:
    """[v/3, 3v] clipped to the registry's [low, high]; without the design's observer: around the declared default."""
    near = dataclasses.replace(Settings().observer, params=(("gust_tau_s", 2e-3),))
    g = {p.name: p for p in search_space(TuneSettings(disturbance="gust"), near)}["gust_tau_s"]
    assert (g.low, g.high) == (1e-3, pytest.approx(6e-3))
    g = {p.name: p for p in search_space(TuneSettings(disturbance="gust"))}["gust_tau_s"]
    assert (g.low, g.high) == (pytest.approx(1 / 3), pytest.approx(3.0))


def test_any_draws_from_every_registered_structure() -> None:
    """``disturbance = "any"``: a categorical over every registered structure, each trial with its own extras;
    ``"both"`` keeps meaning constant or ramp."""
    tune = dataclasses.replace(TINY, disturbance="any")
    space, trials = _draw(tune, 30)
    assert {p["disturbance"] for p in trials} == set(structures.STRUCTURE_NAMES)
    assert {p.name: p.structures for p in space}["pole_4"] == ("ramp", "gust")
    for p in trials:
        _within(p, space)
        spec = structures.structure(str(p["disturbance"]))
        assert {f"pole_{i}" for i in range(1, spec.n_states + 1)} <= set(p)
        assert f"pole_{spec.n_states + 1}" not in p
        assert set(spec.params) <= set(p)
        others = {n for s in structures.STRUCTURES if s is not spec for n in s.params}
        assert not others & set(p)
        assert len(apply_params(Settings(), p).observer.poles) == spec.n_states
    _, old = _draw(dataclasses.replace(TINY, disturbance="both"), 20)
    assert {p["disturbance"] for p in old} == {"constant", "ramp"}
    with pytest.raises(ConfigError, match=r"tune\.disturbance"):
        TuneSettings(disturbance="all")


def _fake_rows(Ts: float, obs: object) -> np.ndarray:
    tau = obs.param("fake_tau_s")  # type: ignore[attr-defined]
    a = float(np.exp(-Ts / tau))
    return np.array([[1.0, Ts, 0.0], [0.0, a, 0.0], [0.0, 0.0, a]])


FAKE = DisturbanceStructure(
    name="fake",
    description="a test's five-state structure (fake_tau_s)",
    n_states=5,
    wind_rows=_fake_rows,
    states=(WindState("drift", "N*m/s", "N*m/(rad*s)", "a drift"), WindState("lull", "N*m", "N*m/rad", "a lull")),
    params=("fake_tau_s",),
)


def test_a_structure_added_in_a_test_is_searched(monkeypatch: pytest.MonkeyPatch) -> None:
    """A structure registered here (its spec and its registry line): its poles 4 and 5, its two Q entries (by
    their units) and its setting are searched, and a trial's settings carry them, with no edit of cwstab/tune/."""
    import cwstab.config.control
    import cwstab.registry

    line = Choice("fake", FAKE.description, (Declared("fake_tau_s", 0.5, "s", 0.1, 1e3, "fake decay", per_T=1.0),))
    models = (*cwstab.registry.DISTURBANCE_MODELS, line)
    monkeypatch.setattr(cwstab.registry, "DISTURBANCE_MODELS", models)
    monkeypatch.setattr(cwstab.config.control, "DISTURBANCE_MODELS", models)
    monkeypatch.setattr(structures, "STRUCTURES", (*structures.STRUCTURES, FAKE))
    tune = TuneSettings(disturbance="any", observer="both")
    space, trials = _draw(tune, 40)
    by_name = {p.name: p for p in space}
    assert by_name["pole_5"].structures == ("fake",)
    assert by_name["pole_4"].structures == ("ramp", "gust", "fake")
    assert (by_name["kalman_q_drift"].low, by_name["kalman_q_drift"].high) == tune.kalman_q_rate  # N·m/s
    assert (by_name["kalman_q_lull"].low, by_name["kalman_q_lull"].high) == tune.kalman_q_tau  # N·m
    assert (by_name["fake_tau_s"].low, by_name["fake_tau_s"].high) == (pytest.approx(1 / 6), pytest.approx(1.5))
    fake = [p for p in trials if p["disturbance"] == "fake"]
    assert {p["observer"] for p in fake} == {"place", "kalman"}
    for p in fake:
        _within(p, space)
        obs = apply_params(Settings(), p).observer
        assert obs.param("fake_tau_s") == p["fake_tau_s"]
        if p["observer"] == "place":
            assert [complex(z).real for z in obs.poles] == [p[f"pole_{i}"] for i in range(1, 6)]
        else:
            assert obs.Q[3:] == (p["kalman_q_drift"], p["kalman_q_lull"])
    odd = dataclasses.replace(FAKE, states=(WindState("jerk", "N*m/s^2", "-", "a jerk"),), n_states=4)
    monkeypatch.setattr(structures, "STRUCTURES", (*structures.STRUCTURES[:-1], odd))
    with pytest.raises(ConfigError, match=r"fake wind model's state jerk \(N\*m/s\^2\) has no Kalman Q range"):
        search_space(TuneSettings(disturbance="any", observer="kalman"))
    assert "pole_4" in {p.name for p in search_space(TuneSettings(disturbance="any", observer="place"))}


def test_a_tiny_tune_run_on_the_gust(tmp_path: Path) -> None:
    """Two real trials (the base design and one sampled) of a gust study on the nominal wing: scored, in range."""
    s = dataclasses.replace(Settings(), tune=dataclasses.replace(TINY, disturbance="gust"))
    s = dataclasses.replace(
        s, observer=dataclasses.replace(s.observer, disturbance="gust", poles=(0.6, 0.65, 0.7, 0.75))
    )
    trials = run_study(f"sqlite:///{tmp_path / 'g.db'}", "g", RollModel.nominal(), s, n_trials=2)
    assert len(trials) == 2
    assert trials[0].is_default
    space = search_space(s.tune, s.observer)
    sampled = trials[1].params
    assert {"pole_4", "gust_tau_s"} <= set(sampled)
    _within(sampled, space)
    assert sampled != trials[0].params
    for t in trials:
        assert all(np.isfinite(v) for v in t.values)
        assert apply_params(s, t.params).observer.disturbance == "gust"


def test_tune_md_lists_a_structure_setting_s_range() -> None:
    """tune.md's "Search space" lines name gust_tau_s's range and its rule; constant/ramp ("both") add none."""
    from cwstab.tune.scale import PLANT_KEYS, space_lines

    wing = RollModel.nominal()
    lines = space_lines(wing, dataclasses.replace(Settings(), tune=TuneSettings(disturbance="any")))
    rule = (
        "- `gust_tau_s` = [0.3333, 3] s (gust): [v/3, v×3] of the design's gust_tau_s v = 1 s, "
        "clipped to [0.001, 1e+06]"
    )
    assert lines[len(PLANT_KEYS) :] == [rule]
    both = space_lines(wing, dataclasses.replace(Settings(), tune=TuneSettings(disturbance="both")))
    assert len(both) == len(PLANT_KEYS)


def test_pareto_csv_carries_another_structure_s_parameters(tmp_path: Path) -> None:
    """A gust trial's gust_tau_s and kalman_q_gust are columns after the fixed ones (only when a row has one),
    read back by ``cwstab report``; a constant/ramp table keeps exactly the fixed columns."""
    from cwstab.artifacts.tune import PARETO_COLUMNS, read_pareto_csv, rows_csv

    base = {"trial": 0, "is_default": True, "worst_settle_s": 3.5, "chatter_Nm": 20.0, "observer": "place"}
    plain = rows_csv([{**base, "disturbance": "ramp", "rate_tau_s": 2.0}])
    assert plain.splitlines()[0] == ",".join(PARETO_COLUMNS)
    text = rows_csv([{**base, "disturbance": "constant"}, {**base, "disturbance": "gust", "gust_tau_s": 0.75}])
    assert text.splitlines()[0] == ",".join((*PARETO_COLUMNS, "gust_tau_s"))
    path = tmp_path / "pareto.csv"
    path.write_text(text, encoding="utf-8")
    rows = read_pareto_csv(path)
    assert rows[1]["gust_tau_s"] == 0.75
    assert np.isnan(float(rows[0]["gust_tau_s"]))
