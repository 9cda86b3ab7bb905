"""The bounded solve: DAQP's iteration count over sampled states, the exported cap, the fallback at the cap.

* Over the compare scenarios' states and 1e5 states drawn from a box around them (widened by half
  the range on each side), DAQP from a cold start never needs more than half the exported cap
  (``[mpc] qp_iter_cap``), and every solve ends optimal.
* A design exported with a cap below what a step needs (a state beyond the cap: one iteration
  allowed, hard roll steps on the stress design): the Python DAQP path and the C controller
  (float and double) both reach the cap, count each as a fallback to the saturated explicit law,
  return a finite command within ±τmax, and agree with each other.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.verify.ctypes_controller import CompiledController
from cwstab.verify.qp_bound import CAP_MARGIN, iteration_bound

READINGS = [0.0] * 5 + [0.04] * 10 + [-0.04] * 10 + [0.0] * 10  # rad: hard steps the QP must work for


@pytest.mark.slow
def test_sampled_iteration_bound_within_cap() -> None:
    s = Settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    b = iteration_bound(design, s, n_box=100_000)
    print(f"\n{b}")
    assert b.n_states >= 100_000
    assert b.failures == 0
    assert b.worst >= b.worst_scenarios >= 1
    assert b.cap_ok, f"cap {b.cap} < {CAP_MARGIN} x worst {b.worst}"


def _low_cap_design() -> EstimationMPCDesign:
    s = Settings()
    s = replace(s, mpc=replace(s.mpc, qp_iter_cap=1, r_torque=0.1, theta_max_rad=0.005))
    return design_estimation_mpc(RollModel.nominal(), s)


def test_python_daqp_reaches_cap_and_falls_back() -> None:
    design = _low_cap_design()
    qp = DaqpQP(design.qp)
    ctrl = EstimationMPC(design, qp)
    flags = []
    for y in READINGS:
        tau = ctrl.step(y)
        flags.append(qp.last_exitflag)
        assert math.isfinite(tau)
        assert abs(tau) <= design.tau_max
    assert ctrl.qp_fallbacks == flags.count(-4) > 0  # DAQP_EXIT_ITERLIMIT, each one a fallback


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_c_reaches_cap_and_falls_back(tmp_path: Path, daqp_src: Path, daqp_objects: DaqpObjects, double: bool) -> None:
    design = _low_cap_design()
    (tmp_path / HEADER_NAME).write_text(render_gains_header(design, "cap-test", double=double))
    write_controller_sources(tmp_path, double=double)
    assert "#define CWSTAB_QP_ITER_CAP 1 " in (tmp_path / HEADER_NAME).read_text()
    with daqp_objects.lock() as cache:
        lib = compile_shared(tmp_path, daqp_src, double=double, constrained=True, daqp_cache=cache)
    c = CompiledController(lib, design)
    py = EstimationMPC(design, DaqpQP(design.qp))
    try:
        c.reset()
        tau_c = np.array([c.step(y) for y in READINGS])
        tau_py = np.array([py.step(y) for y in READINGS])
        assert np.all(np.isfinite(tau_c))
        assert np.max(np.abs(tau_c)) <= design.tau_max
        assert c.qp_iter_cap_hits > 0
        assert c.qp_fallbacks >= c.qp_iter_cap_hits
        assert c.qp_fallbacks == py.qp_fallbacks
        tol = 1e-9 if double else 1e-3
        assert np.max(np.abs(tau_c - tau_py)) < tol * design.tau_max
    finally:
        c.close()


def test_design_md_states_the_qp_and_its_cap(tmp_path: Path) -> None:
    """design.md carries the QP's size and cap (and the sampled bound when ``--target`` builds the firmware)."""
    from cwstab.steps.design import design_step
    from cwstab.verify.qp_bound import design_md_section

    s = Settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    text = design_md_section(design, s, sample=False)
    assert "7 free moves over Np = 30" in text
    assert "15 variables, 31 constraints" in text
    assert "Iteration cap 100" in text
    design_step(None, None, None, tmp_path / "d")
    assert text in (tmp_path / "d" / "design.md").read_text(encoding="utf-8")
