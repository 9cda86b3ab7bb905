"""The review's and the sweep's loops are the interconnection of the families' realisations, equal to the old rows."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path
from types import ModuleType

import control
import numpy as np
import pytest
from module_helpers import load_module

from cwstab.config import Settings
from cwstab.controllers.context import BuildContext
from cwstab.controllers.registry import CONTROLLER_NAMES, CONTROLLERS, linear_realisation
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.loop import closed_loop, mpc_realisation, plant_from_discrete, plant_realisation
from cwstab.errors import DesignError
from cwstab.limit.youla import YoulaReplay
from cwstab.model import RollModel
from cwstab.realisation import Realisation, interconnect, static_gain

ROOT = Path(__file__).resolve().parents[1]


def _snapshot() -> ModuleType:
    return load_module(ROOT / "tests" / "reference" / "loop_snapshot.py")


@pytest.mark.slow
def test_the_60_comparison_loops_equal_the_hand_built_ones() -> None:
    """Every loop matrix (fingerprint), spectral radius, grid radius and margin equals the golden to 1e-12."""
    snap = _snapshot()
    _, gold = snap.compute()
    golden = snap.read_golden()
    assert sum(k.endswith("/Mv") for k in golden) == 60
    assert snap.compare({k: np.ravel(v) for k, v in gold.items()}, golden) == []


def test_the_golden_catches_a_changed_gain() -> None:
    """The fingerprint of a loop moves when one gain moves by 1e-9 (the comparison is not vacuous)."""
    snap = _snapshot()
    s = snap.settings("place")
    design = design_estimation_mpc(RollModel.nominal(), s)
    pb = snap.plants(design.model, design.Ts, snap.PLANTS)  # the batch sets the buffer length
    golden = {"k": snap.read_golden()["place/pid/0/Mv"]}
    assert snap.compare({"k": snap.fingerprint(snap.loop_of("pid", design, s, pb)[0])}, golden) == []
    s2 = dataclasses.replace(s, pid=dataclasses.replace(s.pid, Kp=s.pid.Kp * (1 + 1e-9)))
    assert snap.compare({"k": snap.fingerprint(snap.loop_of("pid", design, s2, pb)[0])}, golden) != []


def _string_literals(path: Path) -> set[str]:
    return {n.value for n in ast.walk(ast.parse(path.read_text(encoding="utf-8"))) if isinstance(n, ast.Constant)}


def test_no_per_controller_rows_in_the_loop_modules() -> None:
    """design/loop.py, sweep/stability.py, design/margins.py and limit/youla.py never match a controller's name."""
    for rel in ("design/loop.py", "sweep/stability.py", "design/margins.py", "design/review.py", "limit/youla.py"):
        found = _string_literals(ROOT / "cwstab" / rel) & set(CONTROLLER_NAMES)
        assert not found, f"{rel}: controller names {found}"
    assert all(c.realise is not None for c in CONTROLLERS)


def test_interconnect_is_python_controls() -> None:
    """The numpy interconnection of plant and MPC equals ``control.interconnect`` of their StateSpace forms."""
    design = design_estimation_mpc(RollModel.nominal(), Settings())
    ctrl = mpc_realisation(design)
    pb = plant_from_discrete(design.dm)
    ours = closed_loop(ctrl, pb)
    plant = plant_realisation(pb, pb.n)
    keep = [i for i, name in enumerate(plant.outputs) if name != "rate"]  # the gyro's signal: no angle MPC reads it
    outs = tuple(plant.outputs[i] for i in keep)
    sys_p = Realisation(
        plant.A[0], plant.B[0], plant.C[keep], plant.D[keep], plant.inputs, outs, plant.states, plant.dt
    )
    theirs = control.interconnect(
        [sys_p.to_control(), ctrl.to_control()], inplist=["tau_w", "imu_noise"], outlist=["theta", "tau_m"]
    )
    np.testing.assert_allclose(ours.A[0], theirs.A, rtol=0, atol=1e-12 * np.abs(theirs.A).max())
    np.testing.assert_allclose(ours.B[0], theirs.B, rtol=0, atol=1e-12 * np.abs(theirs.B).max())
    np.testing.assert_allclose(ours.C, theirs.C, rtol=0, atol=1e-12 * np.abs(theirs.C).max())
    assert list(ours.outputs) == ["theta", "tau_m"]


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_each_family_gives_a_named_realisation(name: str) -> None:
    """Inputs ``theta`` and past commands, output ``tau_m``, at the controller's sample time."""
    s = Settings()
    ctx = BuildContext(RollModel.nominal(), s)
    r = linear_realisation(name, ctx)
    assert r.outputs == ("tau_m",)
    assert r.inputs[0] == "theta"
    assert all(n.startswith("tau_m[k-") for n in r.inputs[1:])
    assert r.dt == pytest.approx(s.pid.Ts if name.startswith("pid") else s.mpc.Ts)
    assert r.to_control().nstates == len(r.states)


def test_interconnect_refuses_what_it_cannot_join() -> None:
    a = static_gain(np.array([[2.0]]), ["u"], ["y"], 0.1)
    b = static_gain(np.array([[3.0]]), ["y"], ["y"], 0.1)
    with pytest.raises(DesignError, match="unique"):
        interconnect([a, b])
    c = static_gain(np.array([[1.0]]), ["y"], ["u"], 0.2)
    with pytest.raises(DesignError, match="sample time"):
        interconnect([a, c])
    with pytest.raises(DesignError, match="singular algebraic loop"):
        interconnect(
            [static_gain(np.array([[1.0]]), ["u"], ["y"], 0.1), static_gain(np.array([[1.0]]), ["y"], ["u"], 0.1)]
        )
    # a well-posed algebraic loop is solved: y = 2u, u = 0.25 y + w  ->  y = 2w / 0.5 = 4w
    loop = interconnect([a, static_gain(np.array([[0.25, 1.0]]), ["y", "w"], ["u"], 0.1)], outputs=["y"])
    assert loop.D[0, 0] == pytest.approx(4.0)


def test_the_youla_recovery_is_the_interconnection() -> None:
    """The causal limit's Q, recovered as a controller and joined with the model, responds as ``d + h∗(q∗d)``."""
    model = RollModel.nominal()
    Ts, n = 0.1, 120
    pb = plant_from_discrete(model.discretize(Ts))
    plant = plant_realisation(pb)
    h = np.zeros(n)  # the model's response to one 1 N·m pulse of one sample
    d = np.zeros(n)  # ... and to a 1 N·m wind step
    xh, xd = np.zeros(plant.A.shape[-1]), np.zeros(plant.A.shape[-1])
    for k in range(n):
        h[k], d[k] = xh[0], xd[0]
        xh = plant.A[0] @ xh + plant.B[0][:, 0] * (k == 0)
        xd = plant.A[0] @ xd + plant.B[0][:, 1]
    q = -3000.0 * np.exp(-0.25 * np.arange(30)) * np.cos(0.3 * np.arange(30))
    youla = YoulaReplay(q, h, Ts, np.inf)
    loop = closed_loop(youla.linear_realisation(), pb)
    assert float(np.max(np.abs(np.linalg.eigvals(loop.A[0])))) < 1.0
    s = np.zeros(loop.A.shape[-1])
    theta, tau = np.zeros(n), np.zeros(n)
    for k in range(n):
        theta[k], tau[k] = loop.C @ s
        s = loop.A[0] @ s + loop.B[0][:, 0]
    np.testing.assert_allclose(tau, np.convolve(q, d)[:n], rtol=0, atol=1e-9 * np.abs(tau).max())
    predicted = d + np.convolve(h, np.convolve(q, d)[:n])[:n]
    np.testing.assert_allclose(theta, predicted, rtol=0, atol=1e-9 * np.abs(predicted).max())
    assert np.abs(theta - d).max() > 0.1 * np.abs(d).max()  # the controller acts
    # and the replay itself, stepped on the same discrete plant, runs the same loop
    xp = np.zeros(plant.A.shape[-1])
    for k in range(n):
        u = youla.step(float(xp[0]))
        assert u == pytest.approx(tau[k], rel=1e-9, abs=1e-9 * np.abs(tau).max())
        xp = plant.A[0] @ xp + plant.B[0][:, 0] * u + plant.B[0][:, 1]


@pytest.mark.parametrize("name", ["pid", "pid_ff"])
def test_the_margins_review_any_family(name: str) -> None:
    """The eigenvalue-scan gain margin of another family's realisation is python-control's classical one of −C P."""
    import warnings

    from cwstab.design import statespace
    from cwstab.design.margins import gain_margins
    from cwstab.realisation import command_buffer, commands_read

    s = Settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    ctrl = linear_realisation(name, BuildContext(RollModel.nominal(), s, design))
    up, _ = gain_margins(design, ctrl)
    # the controller alone keeps its own copy of the commands it reads (in the loop the plant's delay line does)
    alone = interconnect([command_buffer(commands_read(ctrl), ctrl.dt), ctrl], inputs=["theta"], outputs=["tau_m"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gms, *_ = control.stability_margins(
            -control.series(statespace.plant(design), alone.to_control()), returnall=True
        )
    above = [g for g in np.atleast_1d(gms) if g > 1.0]
    assert math.isfinite(up)
    assert min(above) == pytest.approx(up, rel=2e-6)
