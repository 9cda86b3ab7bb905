"""Issue 22, scale: a plant with time ×a and torque ×b (J·b·a², K·b, B·b·a, Td·a, τmax·b) gets, with no config,
the same design in normalised time and the same closed loops: settling times ×a, the same tip displacement,
torques ×b (identify's half of the test is tests/test_identify_data.py)."""

from __future__ import annotations

import math

import pytest

from cwstab.compare.run import run_compare
from cwstab.config import load_settings, with_tau_max
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.defaults import apply_defaults
from cwstab.design.review import review_design
from cwstab.metrics import SettlingSpec, plant_settling
from cwstab.model import RollModel

WING = RollModel(6374.5, 25489.0, 3000.0, 1.0)
A, B = 0.01, 1e-6


def scaled(m: RollModel, a: float, b: float) -> RollModel:
    """``m`` with time ×a and torque ×b."""
    assert m.Td is not None
    return RollModel(m.J * b * a * a, m.K * b, m.B * b * a, m.Td * a)


def test_the_wing_keeps_metrics_py_band_and_a_scaled_plant_scales_it() -> None:
    s = load_settings(None)
    assert plant_settling(WING, apply_defaults(WING, s)) == SettlingSpec()
    small = scaled(WING, A, B)
    spec = plant_settling(small, apply_defaults(small, with_tau_max(s, 800.0 * B)))
    assert spec.min_dwell_s == pytest.approx(A * SettlingSpec().min_dwell_s, rel=1e-12)
    assert spec.quiet_start_s == pytest.approx(A * SettlingSpec().quiet_start_s, rel=1e-12)


@pytest.mark.slow
def test_design_and_compare_are_invariant_under_time_and_torque_scaling() -> None:
    runs, reviews = {}, {}
    for key, m, tmax in (("wing", WING, 800.0), ("scaled", scaled(WING, A, B), 800.0 * B)):
        s = apply_defaults(m, with_tau_max(load_settings(None), tmax))
        d = design_estimation_mpc(m, s)
        reviews[key] = review_design(d, s)
        runs[key] = run_compare(m, s, ["step_50pct"], None, workers=1)
    w, sc = reviews["wing"], reviews["scaled"]
    assert sc.spectral_radius == pytest.approx(w.spectral_radius, rel=1e-9)
    assert sc.grid.n_unstable == w.grid.n_unstable == 0
    for k, mw in runs["wing"].metrics.items():
        ms = runs["scaled"].metrics[k]
        if math.isfinite(mw.settling_time_s):
            assert ms.settling_time_s == pytest.approx(A * mw.settling_time_s, rel=1e-9), k
        else:
            assert not math.isfinite(ms.settling_time_s), k
        assert ms.peak_tip_m == pytest.approx(mw.peak_tip_m, rel=1e-9), k
        rw, rs = runs["wing"].runs[k], runs["scaled"].runs[k]
        assert abs(rs.tau_applied).max() == pytest.approx(B * abs(rw.tau_applied).max(), rel=1e-9), k
