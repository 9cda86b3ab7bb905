"""The default scenarios of a plant: the wing's lb set on the paper's wing, τmax-relative ones elsewhere (issue 22)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cwstab.config import Settings, settings_from_mapping, with_tau_max
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import (
    PIL_SET,
    PLANT_SET,
    SWEEP_SET,
    WING_SWEEP_SET,
    default_set,
    is_paper_wing,
    plant_tables,
    sweep_names,
    time_scale,
)
from cwstab.simulate.scenarios import BUILTIN_TABLES, all_scenarios, scenario_from_mapping, select_scenarios
from cwstab.sweep.spec import sweep_scenarios

RIG = RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)
RIG_SETTINGS = with_tau_max(Settings(), 0.05)


def test_the_rule_for_the_papers_wing() -> None:
    assert is_paper_wing(None)
    assert is_paper_wing(RollModel.nominal())
    assert is_paper_wing(RollModel(J=6379.57, K=25503.3, B=3020.0, Td=1.0011))  # the bundled logs' model
    assert is_paper_wing(RollModel.nominal().scaled(J=1.29, K=0.71, B=1.3))  # the design review's grid is the wing
    assert not is_paper_wing(RollModel.nominal().scaled(J=1.31))
    assert not is_paper_wing(RollModel.nominal().with_delay(0.5))  # another actuator delay: another plant
    assert not is_paper_wing(RIG)
    assert not is_paper_wing(dataclasses.replace(RollModel.nominal(), Td=0.9, Tm=0.5))  # Td + Tm counts


def test_time_scale_is_the_plants() -> None:
    assert time_scale(RollModel.nominal()) == 10.0  # 10 delays beat the 3.1 s period
    assert time_scale(RIG) == 3.0  # 2π√(J/K) = 2.96 s beats 10 × 46 ms
    scaled = RollModel(J=6374.5 * 1e-6 * 1e-4, K=25489 * 1e-6, B=3000 * 1e-6 * 1e-2, Td=0.01)  # time ×0.01
    assert time_scale(scaled) == pytest.approx(0.1)
    assert time_scale(RollModel(J=95.0, K=0.0, B=207.0, Td=0.0)) == pytest.approx(2.9)  # integrating: 2πJ/B


def test_plant_set_on_the_wings_scale_is_the_wings_layout() -> None:
    """With T = 10 s and τmax = 800 N·m the plant set has the lb set's times and durations."""
    t = plant_tables(RollModel.nominal(), 800.0)
    assert tuple(t) == PLANT_SET
    for mine, wing in (("step_50pct", "step_15lb"), ("square_gust_50pct", "square_gust_15lb")):
        assert t[mine]["times_s"] == BUILTIN_TABLES[wing]["times_s"]
        assert t[mine]["duration_s"] == BUILTIN_TABLES[wing]["duration_s"]
    assert t["wind_profile_pct"]["times_s"] == BUILTIN_TABLES["wind_profile"]["times_s"]
    assert t["cosine_gust_50pct"]["start_s"] == BUILTIN_TABLES["cosine_gust"]["start_s"]
    assert t["cosine_gust_50pct"]["length_s"] == BUILTIN_TABLES["cosine_gust"]["length_s"]
    assert t["step_50pct"]["torques_Nm"] == [400.0]
    assert t["step_90pct"]["torques_Nm"] == [720.0]


def test_rig_defaults_are_relative_to_tau_max_and_scaled_in_time() -> None:
    chosen = select_scenarios(RIG_SETTINGS, None, model=RIG)
    assert [s.name for s in chosen] == list(PLANT_SET)
    tmax = 0.05
    for sc in chosen:
        t = np.linspace(0.0, sc.duration_s, 2001)
        tau = sc.tau_w(t, RIG_SETTINGS)
        assert np.max(np.abs(tau)) <= 0.9 * tmax + 1e-12
        assert sc.duration_s <= 12 * time_scale(RIG)
    step = chosen[0]
    assert step.tau_w(np.array([2.9, 3.0]), RIG_SETTINGS).tolist() == [0.0, 0.025]
    gust = next(s for s in chosen if s.name == "cosine_gust_50pct")
    mid = gust.edges()[0] + 0.3 * 3.0
    assert gust.tau_w(np.array([mid]), RIG_SETTINGS)[0] == pytest.approx(0.025)
    faults = next(s for s in chosen if s.name == "step_50pct_faults")
    assert faults.sensor != select_scenarios(RIG_SETTINGS, ["step_50pct"], model=RIG)[0].sensor


def test_wing_defaults_unchanged_and_both_sets_known_by_name() -> None:
    assert list(all_scenarios(Settings())) == list(BUILTIN_TABLES)
    assert list(all_scenarios(Settings(), RollModel.nominal())) == list(BUILTIN_TABLES)
    assert [s.name for s in select_scenarios(Settings(), ["step_50pct"])] == ["step_50pct"]
    assert [s.name for s in select_scenarios(RIG_SETTINGS, ["step_15lb"], model=RIG)] == ["step_15lb"]
    mine = settings_from_mapping(
        {"scenarios": {"mine": {"kind": "torque_steps", "duration_s": 5.0, "times_s": [1.0], "torques_Nm": [0.01]}}}
    )
    assert [s.name for s in select_scenarios(mine, None, model=RIG)] == [*PLANT_SET, "mine"]
    with pytest.raises(ConfigError, match="unknown"):
        select_scenarios(RIG_SETTINGS, ["nope"], model=RIG)


def test_the_studies_use_the_plants_set() -> None:
    assert sweep_names(WING_SWEEP_SET, RIG) == SWEEP_SET
    assert sweep_names(WING_SWEEP_SET, None) == WING_SWEEP_SET
    assert sweep_names(("step_15lb",), RIG) == ("step_15lb",)  # a chosen list is kept
    assert [s.name for s in sweep_scenarios(RIG_SETTINGS, WING_SWEEP_SET, RIG)] == list(SWEEP_SET)
    assert default_set(RIG, ("step_15lb",), PIL_SET) == PIL_SET


def test_cosine_gust_in_newton_metres_or_kmh_not_both() -> None:
    base = {"kind": "cosine_gust", "duration_s": 10.0, "start_s": 1.0, "length_s": 2.0}
    sc = scenario_from_mapping("g", {**base, "peak_Nm": 3.0, "base_Nm": 1.0})
    assert sc.tau_w(np.array([0.0, 2.0]), Settings()).tolist() == [1.0, 3.0]
    with pytest.raises(ConfigError, match=r"scenarios\.g: give the gust in km/h .* not both"):
        scenario_from_mapping("g", {**base, "peak_Nm": 3.0, "peak_kmh": 5.0})
    with pytest.raises(ConfigError, match=r"scenarios\.g\.peak_kmh: missing"):
        scenario_from_mapping("g", base)
