"""Issue 22: the torque-limit study of ``compare.md`` on any plant (cwstab/torque_study.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from cwstab.compare.page import compare_markdown
from cwstab.compare.run import run_compare, total_sim_seconds
from cwstab.config import Settings, load_settings, with_tau_max
from cwstab.design.defaults import apply_defaults
from cwstab.model import RollModel
from cwstab.simulate.scenarios import select_scenarios
from cwstab.torque_study import (
    MPC_NAMES,
    STUDY_R_TORQUE,
    reference_weight,
    study_note,
    study_scenario,
    study_settings,
    study_weights,
)

RIG = RollModel(J=0.02, K=0.09, B=0.006, Td=0.046)
"""The simulated tabletop rig of tests/data/rig (τmax 0.05 N·m, encoder σ 0.05°, arm 0.15 m)."""


def rig_settings(config: Path | None = None) -> Settings:
    s = with_tau_max(load_settings(config), 0.05)
    s = dataclasses.replace(
        s,
        noise=dataclasses.replace(s.noise, imu_sigma_deg=0.05),
        wing=dataclasses.replace(s.wing, span_m=0.3),
    )
    return apply_defaults(RIG, s)


@pytest.mark.parametrize("model", [None, RollModel.nominal()], ids=["no-model", "nominal"])
def test_the_wing_runs_todays_study(model: RollModel | None) -> None:
    s = Settings()
    assert study_scenario(model) == "step_30lb"
    assert study_weights(model, s) == STUDY_R_TORQUE == (0.1, 0.03)
    assert [r for r, _ in study_settings(s, model)] == [0.1, 0.03]
    assert "30 lb weight step" in study_note("step_30lb", 800.0)


def test_the_rig_study_is_relative_to_its_own_tau_max() -> None:
    s = rig_settings()
    assert study_scenario(RIG) == "step_90pct"
    ref = reference_weight(RIG, s)
    assert ref == pytest.approx((800.0 / 0.05) ** 2, rel=1e-12)  # the rig's default r_torque
    assert ref == s.mpc.r_torque  # no config: the design's weight is the default
    assert study_weights(RIG, s) == pytest.approx((0.1 * ref, 0.03 * ref), rel=1e-12)
    note = study_note("step_90pct", 0.05)
    assert "0.9 τmax = 0.05 N·m" in note
    assert "lb" not in note
    # the progress total counts the study on the rig's scenario (two more weights × two MPCs)
    sc = select_scenarios(s, ["step_90pct"], model=RIG)
    assert total_sim_seconds(sc, list(MPC_NAMES), s, RIG) == pytest.approx(6 * sc[0].duration_s)
    assert total_sim_seconds(sc, list(MPC_NAMES), s) == pytest.approx(2 * sc[0].duration_s)  # the wing's: none


@pytest.mark.slow
def test_compare_runs_the_study_on_the_rig(tmp_path: Path) -> None:
    # at Ts = T/10, as tests/test_project.py: the study on the rig's scale is tested, not the very quiet rule's
    # T/40 design (docs/design.md), which has four times the steps and horizon; the weights do not depend on Ts
    (tmp_path / "ts.toml").write_text("[mpc]\nTs = 0.05\n")
    s = rig_settings(tmp_path / "ts.toml")
    assert s.mpc.Ts == 0.05
    res = run_compare(RIG, s, ["step_90pct"], list(MPC_NAMES), workers=1)
    st = res.study
    assert st is not None
    assert st.scenario == "step_90pct"
    ref = reference_weight(RIG, s)
    assert st.r_values == pytest.approx((ref, 0.1 * ref, 0.03 * ref), rel=1e-12)
    for (_, _), m in st.metrics.items():
        assert math.isfinite(m.settling_time_s)  # a 0.9 τmax step on the rig settles at every weight
        assert m.max_torque_Nm <= 0.05 + 1e-12
    # the more aggressive weights sit at the limit longer (the limit binds: what the study is for)
    sat = [st.metrics[(r, MPC_NAMES[0])].saturated_frac for r in st.r_values]
    assert sat[0] > 0.0
    assert sat[2] > sat[0]
    md = compare_markdown(res)
    assert "## Torque limit: when does the constrained MPC pay off? (step_90pct)" in md
    assert "±τmax = ±0.05 N·m" in md
    assert "| 7.68e+06 | 0.03 | `mpc_constrained` |" in md
