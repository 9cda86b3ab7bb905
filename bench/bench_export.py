"""The exported controller: host timing, target footprint, per-step instruction counts, DAQP iterations.

1. Host: per-step time of the constrained MPC's QP paths (cvxpy vs DAQP, closed loop of
   ``step_30lb``), of the C controller through ctypes and in a pure-C loop (``tests/c_harness.c``).
2. Target (Cortex-M4F, float32, -Os; needs ``arm-none-eabi-gcc`` and ``qemu-system-arm``): the
   footprint of both builds for the default design, for the design without move blocking (all 30
   moves, every output constrained: what the default replaced) and, when present, for the
   identified model of ``make report`` (``build/model.toml``); the PIL suite's per-step instruction
   counts; the DAQP iteration counts over 1e5 sampled states (:mod:`cwstab.verify.qp_bound`).
3. The closed loop of the six scenarios with the default move blocking vs none (settling, IAE).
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
from cwstab.controllers.mpc.qp_cvxpy import CvxpyQP
from cwstab.controllers.mpc.qp_daqp import DaqpQP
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


def _target(settings: Settings) -> None:
    import math
    import shutil
    from dataclasses import replace

    from cwstab.artifacts.model_toml import read_model_toml
    from cwstab.controllers.registry import c_variants
    from cwstab.export.firmware import build_firmware
    from cwstab.metrics import compute_metrics
    from cwstab.steps.target import ensemble_spec
    from cwstab.verify.pil import export_design, format_run, run_pil_suite
    from cwstab.verify.qp_bound import iteration_bound

    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        print("target: skipped (arm-none-eabi-gcc / qemu-system-arm missing: `make pil-tools`)")
        return
    unblocked = replace(settings, mpc=replace(settings.mpc, blocks=(), constraint_horizon=0))
    designs = [("default", RollModel.nominal(), settings), ("no blocking", RollModel.nominal(), unblocked)]
    ident = Path("build/model.toml")
    if ident.is_file():
        designs.append(("identified (build/model.toml)", read_model_toml(ident), settings))
    with tempfile.TemporaryDirectory() as tmp:
        for label, model, s in designs:
            d = design_estimation_mpc(model, s)
            out = export_design(d, Path(tmp) / label.split()[0])
            fp = build_firmware(out, variants=c_variants(), install=False)
            print(f"footprint, {label} (nv = {d.qp.n_v}, nc = {d.qp.n_c}):")
            for v in fp.variants:
                heap = "none" if not v.allocator else v.allocator
                print(f"  {v.name:18s} flash {v.flash:6d} B  static RAM {v.ram:6d} B  heap {heap}")
        d = design_estimation_mpc(RollModel.nominal(), settings)
        print("PIL suite (default design):")
        for run in run_pil_suite(d, settings, Path(tmp) / "pil"):
            print("  " + format_run(run))
    for label, model, s in designs[:1] + designs[2:]:
        d = design_estimation_mpc(model, s)
        b = iteration_bound(d, s, ensemble=ensemble_spec(d, s, ident if "identified" in label else None))
        per = ", ".join(f"{c.name} {c.worst} over {c.n_states}" for c in b.sources)
        print(
            f"DAQP iterations, {label}: {b.n_states} states, worst {b.worst} ({per}), "
            f"p99 {b.p99:g}, median {b.median:g}, failed {b.failures}; cap {b.cap}"
        )
    print("closed loop, default move blocking vs none (six scenarios, default noise):")
    for con in (False, True):
        worst_ts, worst_iae = 0.0, 0.0
        for sc in select_scenarios(settings):
            m = {}
            for key, s in (("blocked", settings), ("full", unblocked)):
                d = design_estimation_mpc(RollModel.nominal(), s)
                c = EstimationMPC(d, DaqpQP(d.qp) if con else None)
                m[key] = compute_metrics(simulate(c, make_plant(d.model, s, d.Ts), sc, s))
            ts = m["blocked"].settling_time_s / m["full"].settling_time_s - 1
            iae = m["blocked"].iae_m_s / m["full"].iae_m_s - 1
            worst_ts = max(worst_ts, abs(ts) if math.isfinite(ts) else 0.0)
            worst_iae = max(worst_iae, abs(iae))
        kind = "constrained (DAQP)" if con else "unconstrained"
        print(
            f"  {kind:20s} worst |settling change| {worst_ts * 100:.2f} %, worst |IAE change| {worst_iae * 100:.2f} %"
        )


if __name__ == "__main__":
    main()
    _target(Settings())
