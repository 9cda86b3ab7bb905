"""The joint causal limit of bench/sensors_joint_limit.py on a tiny case (today's angle at the control rate, short
scenarios, few taps): one Q for two scenarios is no faster than each scenario's own limit, it is feasible at a
large r, the Q found settles each scenario within r*·limit, and one bisection step below r* it is infeasible."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

from cwstab.config import Settings
from cwstab.limit import causal_limit
from cwstab.model import RollModel
from cwstab.simulate.scenarios import scenario_from_mapping

pytestmark = pytest.mark.slow  # a dozen small SOCPs

ROOT = Path(__file__).resolve().parents[1]
TAPS = 60
CAP = 22.6
GUST = scenario_from_mapping(
    "short_gust", {"kind": "cosine_gust", "duration_s": 12.0, "start_s": 1.0, "length_s": 4.0, "peak_kmh": 10.0}
)
STEP = scenario_from_mapping(
    "short_step", {"kind": "weight_steps", "duration_s": 10.0, "times_s": [1.0], "weights_lb": [15.0]}
)


def bench() -> ModuleType:
    """bench/sensors_joint_limit.py as a module."""
    spec = importlib.util.spec_from_file_location("sensors_joint_limit", ROOT / "bench" / "sensors_joint_limit.py")
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_joint_is_no_faster_than_each_limit_and_feasible_when_loose() -> None:
    mod = bench()
    settings, model = Settings(), RollModel.nominal()
    Ts = settings.mpc.Ts
    own = {sc.name: causal_limit(model, settings, sc, CAP, n_taps=TAPS).settling_time_s for sc in (GUST, STEP)}
    assert all(math.isfinite(t) and t > 0 for t in own.values())
    setup = mod.JointSetup(model, settings, ((GUST, own[GUST.name]), (STEP, own[STEP.name])), CAP, None, n_taps=TAPS)
    loose = mod.solve_at(setup, 3.0)
    assert loose.feasible
    # below the target's own limit (one sample less) no Q exists, whatever the other scenario asks
    assert not mod.solve_at(setup, (own[GUST.name] - Ts) / own[GUST.name]).feasible
    steps: list[object] = []
    r_star, best = mod.joint_bisect(setup, lo=0.5, hi=3.0, top=3.0, tol=0.05, report=steps.append)
    assert best is not None
    assert best.feasible
    assert best.r == r_star
    assert r_star >= 1.0 - Ts / min(own.values()) - 0.05  # the bisection started at 0.5: r* ≥ 1 is found
    settles = mod.socp_settles(best.problem, best.v)
    for (sc, lim), st in zip(setup.items, settles, strict=True):
        assert lim - 1e-9 <= st <= mod.samples(r_star * lim, Ts) * Ts + 1e-9, sc.name
    assert not mod.solve_at(setup, r_star - 0.05).feasible
    assert len(steps) >= 5
