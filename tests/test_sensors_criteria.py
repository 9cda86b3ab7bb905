"""The chosen angle + gyro @ 100 Hz design of issue 21 (examples/gyro_100hz.toml, docs/control.md), as documented:
every plant of the issue's tuning grid stable and the 15 lb step settled at least 15 % sooner than today's default
at no more torque chatter — through the functions of ``bench/bench_sensors_criteria.py`` (``--quick`` runs the same;
``make bench`` runs all six scenarios).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType

from module_helpers import load_module

from cwstab.config import load_settings

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "examples" / "gyro_100hz.toml"


def bench() -> ModuleType:
    """bench/bench_sensors_criteria.py as a module."""
    return load_module(ROOT / "bench" / "bench_sensors_criteria.py")


def test_the_documented_design_is_the_imu_estimator_on_angle_and_gyro_at_100_hz() -> None:
    s = load_settings(CONFIG)
    assert (s.observer.method, s.observer.sensors) == ("kalman", "all")
    (imu,) = s.sensors.imu
    assert set(imu.channels) == {"angle", "rate"}
    assert imu.rate_hz == 100.0
    assert math.isclose(imu.rate_sigma_deg_s, 0.0099 * math.sqrt(10.0), rel_tol=0.01)  # the PX4 gyro at 100 Hz


def test_grid_stable_and_beats_the_default_on_the_15lb_step() -> None:
    b = bench()
    n_unstable, radius, gain_margin, _ = b.review(b.chosen())
    assert n_unstable == 0
    assert radius < 1.0
    assert gain_margin > 1.0
    t_default, _, chatter_default = b.run(b.default(), "step_15lb")
    t_chosen, _, chatter_chosen = b.run(b.chosen(), "step_15lb")
    assert t_chosen <= b.STEP_GAIN * t_default + 1e-9
    assert chatter_chosen <= chatter_default


def test_verdicts() -> None:
    b = bench()
    assert b.verdict(2.2, 3.06, 2.0) == "met"
    assert b.verdict(2.4, 3.06, 2.0) == "not met (target met; 1.15× limit not met)"
    assert b.verdict(3.1, 3.06, 2.8) == "not met (target not met; 1.15× limit met)"
    assert b.verdict(5.0, 4.0, 4.9).startswith("out of reach (1.05× of limit instead): met")
    assert b.verdict(5.2, 4.0, 4.9).endswith("not met")
