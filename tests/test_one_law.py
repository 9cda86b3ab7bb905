"""Issue 18 items 1–2: one registry line per family; the observer and the MPC law written once for 1 or N plants."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cwstab.config import Settings
from cwstab.controllers.mpc import BatchMPC, EstimationMPC
from cwstab.controllers.mpc.law import MPCLaw
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.controllers.names import FAMILIES, REGISTERED_NAMES
from cwstab.controllers.registry import CONTROLLER_NAMES, CONTROLLERS, family_specs
from cwstab.design.bundle import design_estimation_mpc
from cwstab.estimators.observer import BatchObserver, DisturbanceObserver, ObserverLaw
from cwstab.estimators.registry import STRUCTURE_NAMES, STRUCTURES
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.model import RollModel
from cwstab.registry import DISTURBANCE_MODELS, Choice, names

ROOT = Path(__file__).resolve().parents[1] / "cwstab"
SETTINGS = Settings()
DESIGN = design_estimation_mpc(RollModel.nominal(), SETTINGS)


def _declares(init: Path, *targets: str) -> bool:
    """Whether the module assigns one of ``targets`` at its top level."""
    tree = ast.parse(init.read_text(encoding="utf-8"))
    for node in tree.body:
        for t in node.targets if isinstance(node, ast.Assign) else []:
            if isinstance(t, ast.Name) and t.id in targets:
                return True
    return False


def test_the_controller_choice_list_is_the_registry() -> None:
    """``--help``'s names are the registry's, folder by folder in report order; every family folder is listed."""
    assert REGISTERED_NAMES == CONTROLLER_NAMES == tuple(c.name for c in CONTROLLERS)
    for folder, declared in FAMILIES.items():
        assert tuple(s.name for s in family_specs(folder)) == declared, folder
    folders = {p.parent.name for p in ROOT.glob("controllers/*/__init__.py") if _declares(p, "SPEC", "SPECS")}
    assert folders == set(FAMILIES)


def test_the_structure_choice_list_is_the_registry() -> None:
    """``[observer] disturbance`` validates against the entries whose folders the registry takes, in order."""
    assert names(DISTURBANCE_MODELS) == STRUCTURE_NAMES
    assert tuple(Choice(s.name, s.description) for s in STRUCTURES) == DISTURBANCE_MODELS
    assert all(isinstance(s, DisturbanceStructure) for s in STRUCTURES)
    folders = {p.parent.name for p in ROOT.glob("estimators/*/__init__.py") if _declares(p, "SPEC")}
    assert folders == set(STRUCTURE_NAMES)


def test_the_single_run_and_the_batch_run_the_same_law() -> None:
    """No class re-implements the observer update or the MPC law: the one plant and N rows inherit the one text."""
    for cls in (DisturbanceObserver, BatchObserver):
        assert issubclass(cls, ObserverLaw)
        assert not {"observe", "update", "guard"} & set(vars(cls)), cls
    for cls in (EstimationMPC, BatchMPC):
        assert issubclass(cls, MPCLaw)
        assert not {"free_response", "_free", "_plan", "_constrained", "_inside"} & set(vars(cls)), cls


def _readings(n: int, rows: int, seed: int = 5) -> np.ndarray:
    """(n, rows) roll readings: a decaying swing with noise, a NaN burst, a spike."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)[:, None]
    y = 0.15 * np.exp(-k / 300.0) * np.cos(k / 12.0 + np.arange(rows)) + 2e-3 * rng.standard_normal((n, rows))
    y[n // 4 : n // 4 + 10, 0] = np.nan
    y[n // 2 + 10, -1] = 1.0
    return np.asarray(y)


@pytest.mark.parametrize("constrained", [False, True])
def test_one_row_of_the_batch_is_the_single_run(constrained: bool) -> None:
    """Open loop on the same readings (a NaN burst, a spike, commands at ±τmax): the batched law's row i is the
    single run's to rounding, counters and QP use included; large gains make the bounds bind."""
    ys = 4.0 * _readings(300, 3)
    batch = BatchMPC(DESIGN, 3, constrained=constrained)
    singles = [EstimationMPC(DESIGN, DaqpQP(DESIGN.qp) if constrained else None) for _ in range(3)]
    bound = 0
    for y in ys:
        tb = batch.step(y)
        for i, c in enumerate(singles):
            t = c.step(float(y[i]))
            assert math.isfinite(t)
            assert abs(t) <= DESIGN.tau_max
            assert abs(tb[i] - t) <= 1e-9 * DESIGN.tau_max
            assert abs(batch.tau_w_hat[i] - c.tau_w_hat) <= 1e-9 * DESIGN.tau_max
            bound += abs(t) >= DESIGN.tau_max
    assert bound > 0
    for i, c in enumerate(singles):
        assert (int(batch.rejected[i]), int(batch.failures[i])) == (c.rejected_samples, c.sensor_failures)
        assert int(batch.qp_fallbacks[i]) == c.qp_fallbacks == 0
    if constrained:  # the batch screens: it solves only where a bound is active, the single run every step
        assert 0 < batch.qp_solves < sum(c.qp_solves for c in singles) == 3 * len(ys)


def test_a_batch_row_does_not_depend_on_the_others_constrained() -> None:
    """The batched constrained MPC's rows alone or among others: bit for bit until a QP is solved (element-wise
    sums, no BLAS blocking), then to the solver's tolerance (the rows share one warm-started DAQP workspace)."""
    ys = 4.0 * _readings(200, 5)
    full, part = BatchMPC(DESIGN, 5, constrained=True), BatchMPC(DESIGN, 2, constrained=True)
    exact = 0
    for y in ys:
        a, b = full.step(y), part.step(y[1:3])
        if full.qp_solves == 0:
            assert np.array_equal(a[1:3], b)
            exact += 1
        assert np.max(np.abs(a[1:3] - b)) <= 1e-9 * DESIGN.tau_max
    assert exact > 3
    assert full.qp_solves > 0


def test_a_failed_qp_is_a_counted_fallback_in_both_forms() -> None:
    """A solver that raises: the explicit law flies, one fallback per solve, in the single run and per batch row."""

    class Broken:
        def solve(self, F: np.ndarray, tau_w_hat: float) -> np.ndarray | None:
            raise RuntimeError("solver down")

    single = EstimationMPC(DESIGN, Broken())
    ref = EstimationMPC(DESIGN, None)
    batch = BatchMPC(DESIGN, 2, constrained=True)
    batch._qp_path = Broken()  # the batched law's QP path, as built: swapped for the broken one
    for y in 4.0 * _readings(100, 2)[:, 0]:
        t, r = single.step(float(y)), ref.step(float(y))
        assert t == r
        tb = batch.step(np.array([y, y]))
        assert abs(tb[0] - r) <= 1e-9 * DESIGN.tau_max
    assert single.qp_fallbacks == 100
    assert single.last_U is None
    assert batch.qp_fallbacks[0] == batch.qp_fallbacks[1] == batch.qp_solves // 2 > 0


def test_ramp_wind_model_runs_the_same_law() -> None:
    """The ramp structure's fourth state and γ_r term: the batch row equals the single run."""
    obs = dataclasses.replace(SETTINGS.observer, disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=2.0)
    d = design_estimation_mpc(RollModel.nominal(), dataclasses.replace(SETTINGS, observer=obs))
    assert d.mpc.gamma_rate is not None
    batch, single = BatchMPC(d, 1), EstimationMPC(d)
    for y in 4.0 * _readings(200, 1)[:, 0]:
        assert abs(batch.step(np.array([y]))[0] - single.step(float(y))) <= 1e-9 * d.tau_max
    assert single.estimator.x_hat.shape == (4,)
