"""The compiled C behind the Controller protocol (the ``--c`` variant of ``compare --design``).

The exported files of a design are compiled and loaded by
:func:`cwstab.verify.ctypes_controller.compiled_controllers`; ``simulate`` runs them exactly as it
runs the Python controllers, and the closed loops agree to the equivalence tolerance.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from cwstab.config import ObserverSettings, Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import design_estimation_mpc
from cwstab.errors import ConfigError, ExportError
from cwstab.export.c_build import find_daqp_sources
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios
from cwstab.verify.ctypes_controller import compiled_controllers

pytestmark = [pytest.mark.slow, pytest.mark.c]  # compiles and runs C (> 5 s)


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_compiled_controllers_run_in_simulate(tmp_path: Path, double: bool) -> None:
    if find_daqp_sources() is None:
        msg = "DAQP C sources missing: run `make daqp`"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    s = Settings()
    design = design_estimation_mpc(RollModel.nominal(), s)
    (tmp_path / HEADER_NAME).write_text(render_gains_header(design, "compare-c", double=double))
    write_controller_sources(tmp_path, double=double)
    before = sorted(p.name for p in tmp_path.iterdir())
    ctrls = compiled_controllers(design, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # the design directory is not written to
    (sc,) = select_scenarios(s, ["step_30lb"])
    for name, c in ctrls.items():
        assert c.name == name
        assert c.constrained is (name == "mpc_constrained")
        assert c.double is double
        py = EstimationMPC(design, DaqpQP(design.qp) if c.constrained else None)
        r_c = simulate(c, make_plant(design.model, s, design.Ts), sc, s)  # type: ignore[arg-type]
        r_py = simulate(py, make_plant(design.model, s, design.Ts), sc, s)
        tol = 1e-9 if double else 1e-3
        assert np.max(np.abs(r_c.tau_cmd - r_py.tau_cmd)) < tol * design.tau_max
        m_c, m_py = compute_metrics(r_c), compute_metrics(r_py)
        assert m_c.settling_time_s == m_py.settling_time_s
        assert m_c.iae_m_s == pytest.approx(m_py.iae_m_s, rel=1e-3)
        c.close()


def test_compiled_controllers_refuse_what_c_does_not_implement(tmp_path: Path) -> None:
    design = design_estimation_mpc(RollModel.nominal(), Settings())
    (tmp_path / HEADER_NAME).write_text(render_gains_header(design, "x"))
    with pytest.raises(ExportError, match="implements"):
        compiled_controllers(design, tmp_path, ["pid"])
    with pytest.raises(ExportError, match=r"cwstab_gains\.h"):
        compiled_controllers(design, tmp_path / "nowhere")


@pytest.mark.parametrize("wind", ["constant", "ramp"])
def test_compare_design_c_runs_the_exported_c(tmp_path: Path, wind: str) -> None:
    """``compare --design DIR --c``: the MPCs are the compiled C; metrics equal the Python run of the same gains."""
    if find_daqp_sources() is None:
        pytest.skip("DAQP C sources missing: run `make daqp`")
    from cwstab.steps.compare import CompareRequest, compare_step
    from cwstab.steps.design import design_step

    settings = None
    if wind == "ramp":  # the ramp wind model: CWSTAB_NX_AUG = 4 in the exported header
        settings = dataclasses.replace(
            Settings(), observer=ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85))
        )
    design_step(None, None, None, tmp_path / "design", settings=settings)
    nx = 4 if wind == "ramp" else 3
    assert f"#define CWSTAB_NX_AUG {nx} " in (tmp_path / "design" / "cwstab_gains.h").read_text()
    names = ["mpc_unconstrained", "mpc_constrained", "pid"]
    req = CompareRequest(scenarios=["step_15lb"], controllers=names, design_dir=tmp_path / "design", workers=1)
    py = compare_step(req).result
    c = compare_step(dataclasses.replace(req, compiled=True)).result
    tau_max = Settings().wing.tau_max_Nm
    for name in names:
        a, b = py.runs[("step_15lb", name)], c.runs[("step_15lb", name)]
        assert np.max(np.abs(a.tau_cmd - b.tau_cmd)) < 1e-3 * tau_max  # float32 C vs Python
        assert c.metrics[("step_15lb", name)].settling_time_s == py.metrics[("step_15lb", name)].settling_time_s
    # the C really ran: its per-step time is that of the compiled step, far below the Python QP path's
    assert np.median(c.runs[("step_15lb", "mpc_constrained")].step_ns) < np.median(
        py.runs[("step_15lb", "mpc_constrained")].step_ns
    )
    with pytest.raises(ConfigError, match="--design"):
        compare_step(CompareRequest(scenarios=["step_15lb"], compiled=True))
