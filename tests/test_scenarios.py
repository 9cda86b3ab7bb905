"""Scenarios as data: built-ins, vectorised τw(t), config tables and their errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cwstab.config import Settings, load_settings
from cwstab.errors import ConfigError
from cwstab.simulate.scenarios import (
    BUILTIN_TABLES,
    all_scenarios,
    builtin_scenarios,
    scenario_from_mapping,
    select_scenarios,
)
from cwstab.units import lb_torque

S = Settings()
ARM = S.wing.arm_m


def test_builtin_names_and_durations() -> None:
    sc = builtin_scenarios()
    assert list(sc) == [
        "step_15lb",
        "square_gust_15lb",
        "wind_profile",
        "cosine_gust",
        "step_25lb",
        "step_30lb",
        "step_15lb_faults",
    ]
    for s in sc.values():
        assert s.duration_s > 0
        assert s.description
        assert s.edges().size >= 1


def test_step_15lb_torque() -> None:
    s = builtin_scenarios()["step_15lb"]
    t = np.array([0.0, 9.999, 10.0, 30.0, 60.0])
    np.testing.assert_allclose(s.tau_w(t, S), [0, 0, *[lb_torque(15, ARM)] * 3])
    assert lb_torque(15, ARM) == pytest.approx(367.0, abs=0.5)


def test_step_25lb_is_25lb_near_the_limit() -> None:
    s = builtin_scenarios()["step_25lb"]
    tau = s.tau_w(np.array([20.0]), S)[0]
    assert tau == pytest.approx(lb_torque(25, ARM))
    assert 0.7 * S.wing.tau_max_Nm < tau < S.wing.tau_max_Nm


def test_square_gust_is_on_off_every_25s_from_15s() -> None:
    s = builtin_scenarios()["square_gust_15lb"]
    t = np.arange(0.0, s.duration_s, 0.1)
    on = s.tau_w(t, S) > 0
    edges = t[1:][np.diff(on.astype(int)) != 0]
    np.testing.assert_allclose(edges, [15.0, 40.0, 65.0, 90.0], atol=1e-9)
    np.testing.assert_allclose(s.edges(), [15.0, 40.0, 65.0, 90.0])


def test_wind_speed_uses_c_v_abs_v() -> None:
    """8 km/h gives the 15 lb torque (the paper's equivalence); the sign follows the wind."""
    sc = scenario_from_mapping(
        "w", {"kind": "wind_speed", "duration_s": 10, "times_s": [1, 2], "speeds_kmh": [8.0, -4.0]}
    )
    tau = sc.tau_w(np.array([0.5, 1.5, 2.5]), S)
    np.testing.assert_allclose(tau, [0.0, lb_torque(15, ARM), -lb_torque(15, ARM) / 4], rtol=1e-12)
    lin = scenario_from_mapping(
        "l",
        {"kind": "wind_speed", "duration_s": 10, "times_s": [0, 2], "speeds_kmh": [0, 8], "interpolation": "linear"},
    )
    assert lin.tau_w(np.array([1.0]), S)[0] == pytest.approx(lb_torque(15, ARM) / 4)


def test_wind_profile_has_sudden_changes_within_the_limit() -> None:
    s = builtin_scenarios()["wind_profile"]
    t = np.arange(0.0, s.duration_s, 0.1)
    tau = s.tau_w(t, S)
    assert np.count_nonzero(np.diff(tau)) == len(BUILTIN_TABLES["wind_profile"]["times_s"])
    assert tau.max() < S.wing.tau_max_Nm


def test_cosine_gust_shape() -> None:
    s = builtin_scenarios()["cosine_gust"]
    d = BUILTIN_TABLES["cosine_gust"]
    t0, length = d["start_s"], d["length_s"]
    tau = s.tau_w(np.array([t0 - 1, t0, t0 + length / 2, t0 + length, t0 + length + 1]), S)
    peak = lb_torque(15, ARM) * (d["peak_kmh"] / 8.0) ** 2
    np.testing.assert_allclose(tau, [0, 0, peak, 0, 0], atol=1e-9)


def test_vectorised_evaluation_keeps_shape() -> None:
    for s in builtin_scenarios().values():
        t = np.linspace(0, s.duration_s, 1234)
        assert s.tau_w(t, S).shape == t.shape


def test_config_tables_add_and_replace(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[scenarios.step_15lb]\nkind = 'torque_steps'\nduration_s = 5\ntimes_s = [1]\ntorques_Nm = [100]\n"
        "[scenarios.mine]\nkind = 'cosine_gust'\nduration_s = 20\nstart_s = 2\nlength_s = 4\npeak_kmh = 6\n"
        "description = 'my gust'\n",
        encoding="utf-8",
    )
    settings = load_settings(cfg)
    sc = all_scenarios(settings)
    assert list(sc)[-1] == "mine"
    assert sc["step_15lb"].duration_s == 5
    assert sc["step_15lb"].tau_w(np.array([2.0]), settings)[0] == 100.0
    assert [s.name for s in select_scenarios(settings, ["mine"])] == ["mine"]


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"kind": "tornado", "duration_s": 1}, "scenarios.bad.kind"),
        ({"kind": "weight_steps", "duration_s": 1, "times_s": [1]}, "scenarios.bad.weights_lb: missing"),
        ({"kind": "weight_steps", "times_s": [1], "weights_lb": [1]}, "scenarios.bad.duration_s: missing"),
        ({"kind": "weight_steps", "duration_s": 1, "times_s": [1], "weights_lb": [1], "x": 2}, "scenarios.bad.x"),
        ({"kind": "weight_steps", "duration_s": 1, "times_s": [2, 1], "weights_lb": [1, 2]}, "scenarios.bad.times_s"),
        ({"kind": "weight_steps", "duration_s": 1, "times_s": [1, 2], "weights_lb": [1]}, "scenarios.bad.weights_lb"),
        ({"kind": "weight_steps", "duration_s": -1, "times_s": [1], "weights_lb": [1]}, "scenarios.bad.duration_s"),
        ({"kind": "wind_speed", "duration_s": 1, "times_s": [1], "speeds_kmh": ["a"]}, "scenarios.bad.speeds_kmh"),
        (
            {"kind": "wind_speed", "duration_s": 1, "times_s": [1], "speeds_kmh": [1], "interpolation": "cubic"},
            "scenarios.bad.interpolation",
        ),
        (
            {"kind": "cosine_gust", "duration_s": 1, "start_s": 0, "length_s": 0, "peak_kmh": 1},
            "scenarios.bad.length_s",
        ),
    ],
)
def test_invalid_tables_name_the_scenario_and_key(table: dict[str, object], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        scenario_from_mapping("bad", table)


def test_unknown_scenario_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"scenario 'nope': unknown \(known: step_15lb, square_gust_15lb"):
        select_scenarios(S, ["nope"])


def test_invalid_config_scenario_names_the_file(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[scenarios.x]\nkind = 'weight_steps'\nduration_s = 5\ntimes_s = [1]\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"scenarios\.x\.weights_lb: missing"):
        all_scenarios(load_settings(cfg))
