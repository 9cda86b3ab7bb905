"""Per-step time of the constrained MPC's QP paths (cvxpy vs DAQP, same run) and of the exported C controller.

Python paths: the closed loop of ``step_30lb`` (saturating, constraints active) with each QP path;
the per-step time is ``simulate``'s ``perf_counter_ns`` around ``controller.step``. C: the same
measurement sequence through ctypes, and a pure-C timing loop (``tests/c_harness.c --bench``).
Run: ``make bench`` or ``.venv/bin/python bench/run_all.py export``.
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.qp_cvxpy import CvxpyQP
from cwstab.controllers.qp_daqp import DaqpQP
from cwstab.design.bundle import design_estimation_mpc
from cwstab.export.c_build import (
    CController,
    compile_harness,
    compile_shared,
    find_daqp_sources,
)
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios

HARNESS = Path(__file__).resolve().parents[1] / "tests" / "c_harness.c"


def _us(ns: np.ndarray) -> str:
    return f"median {np.median(ns) / 1e3:8.1f} us  mean {np.mean(ns) / 1e3:8.1f} us"


def main() -> None:
    """Print the table."""
    settings = Settings()
    design = design_estimation_mpc(RollModel.nominal(), settings)
    sc = select_scenarios(settings, ["step_30lb"])[0]
    results = {}
    for name, qp in (("cvxpy (Clarabel)", CvxpyQP(design.qp)), ("daqp (Python)", DaqpQP(design.qp))):
        r = simulate(EstimationMPC(design, qp), make_plant(design.model, settings, design.Ts), sc, settings)
        results[name] = r
        print(f"{name:24s} {len(r.t)} steps  {_us(r.step_ns[1:])}", flush=True)
    ratio = np.median(results["cvxpy (Clarabel)"].step_ns[1:]) / np.median(results["daqp (Python)"].step_ns[1:])
    print(f"cvxpy / daqp per-step ratio (medians, same run): {ratio:.1f}x")
    r_unc = simulate(EstimationMPC(design), make_plant(design.model, settings, design.Ts), sc, settings)
    print(f"{'explicit law (Python)':24s} {len(r_unc.t)} steps  {_us(r_unc.step_ns[1:])}")
    csrc = find_daqp_sources()
    if csrc is None:
        print("C controller: skipped (DAQP sources missing: run `make daqp`)")
        return
    meas = results["daqp (Python)"].theta_meas
    with tempfile.TemporaryDirectory() as tmp:
        for double in (False, True):
            out = Path(tmp) / ("double" if double else "float")
            out.mkdir()
            (out / HEADER_NAME).write_text(render_gains_header(design, "bench", double=double))
            write_controller_sources(out, double=double)
            prec = "double" if double else "float32"
            for constrained in (False, True):
                kind = "constrained" if constrained else "unconstrained"
                c = CController(compile_shared(out, csrc, double=double, constrained=constrained))
                ns = np.empty(len(meas))
                for k, y in enumerate(meas):
                    t0 = time.perf_counter_ns()
                    c.step(float(y))
                    ns[k] = time.perf_counter_ns() - t0
                c.close()
                print(f"C {kind:13s} {prec:7s} ctypes   {len(meas)} steps  {_us(ns[1:])}")
                exe = compile_harness(out, csrc, HARNESS, double=double, constrained=constrained)
                p = subprocess.run([str(exe), "--bench", "20000"], capture_output=True, text=True, check=True)
                info = dict(line.split(" ", 1) for line in p.stdout.strip().splitlines())
                print(
                    f"C {kind:13s} {prec:7s} pure C   20000 steps  mean {float(info['ns_per_step']) / 1e3:8.2f} us"
                    f"  (heap from cwstab_init: {info['heap_bytes']} B)"
                )


if __name__ == "__main__":
    main()
