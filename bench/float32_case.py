"""Why the float32 C differs from the float64 Python by ~1e-3 τmax on the blocked stress design (docs/export.md).

Run: ``.venv/bin/python bench/float32_case.py`` (needs ``make daqp``; ≈ 10 s). Prints, for
``wind_profile`` (noise seeds 0, 1): the largest |τ_C − τ_Py|, where; the sensitivity of the double
QP at that step to float32-sized perturbations of its data; the active set and multipliers there.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import daqp
import numpy as np

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.qp_daqp import DaqpQP, daqp_matrices, daqp_vectors
from cwstab.design.bundle import design_estimation_mpc
from cwstab.export.c_build import CController, compile_shared, require_daqp_sources
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios


class _Recording:
    def __init__(self, qp: DaqpQP) -> None:
        self.qp = qp
        self.log: list[tuple[np.ndarray, float]] = []

    def solve(self, F: np.ndarray, tf: float) -> np.ndarray | None:
        self.log.append((F.copy(), tf))
        return self.qp.solve(F, tf)


def main() -> None:
    base = Settings()
    s0 = replace(base, mpc=replace(base.mpc, r_torque=0.1, theta_max_rad=0.005))
    d = design_estimation_mpc(RollModel.nominal(), s0)
    tmp = Path(tempfile.mkdtemp())
    (tmp / HEADER_NAME).write_text(render_gains_header(d, "x", double=False))
    write_controller_sources(tmp, double=False)
    c = CController(compile_shared(tmp, require_daqp_sources(None), double=False, constrained=True))
    H, A = daqp_matrices(d.qp)
    C = np.vstack([np.eye(H.shape[0]), A])
    print(f"cond(H) {np.linalg.cond(H):.3g}; n {H.shape[0]}, m {C.shape[0]}")
    for seed in (0, 1):
        s = replace(s0, noise=replace(s0.noise, seed=seed))
        sc = next(x for x in select_scenarios(s) if x.name == "wind_profile")
        rec = _Recording(DaqpQP(d.qp))
        r = simulate(EstimationMPC(d, rec), make_plant(d.model, s, d.Ts), sc, s)
        c.reset()
        tc = np.array([c.step(float(y)) for y in r.theta_meas])
        e = np.abs(tc - r.tau_cmd) / d.tau_max
        k = int(np.argmax(e))
        print(f"seed {seed}: max {e.max():.3g} tau_max at t = {k * d.Ts:.1f} s ({int((e > 1e-4).sum())} steps > 1e-4)")
        print(f"  tau_py {r.tau_cmd[k]:.2f}, tau_c {tc[k]:.2f}; previous step error {e[k - 1]:.2g}")
        F, tf = rec.log[k]
        q = DaqpQP(d.qp)
        U = q.solve(F, tf)
        assert U is not None
        rng = np.random.default_rng(0)
        du = []
        for _ in range(200):
            Up = q.solve(F * (1 + rng.normal(0, 6e-8, F.size)), tf * (1 + rng.normal(0, 6e-8)))
            assert Up is not None
            du.append(abs(Up[0] - U[0]) / d.tau_max)
        print(f"  double QP, data perturbed by float32-sized errors: max |dU0| {max(du):.2g} tau_max")
        f, bu, bl = daqp_vectors(d.qp, F, float(tf))
        _x, _f, _flag, info = daqp.solve(H, f, A, bu, bl, np.zeros(C.shape[0], dtype=np.int32))
        lam = info["lam"]
        act = np.flatnonzero(np.abs(lam) > 0)
        print(f"  F0/theta_max {F[0] / d.qp.theta_max:.4f}; active rows {act.tolist()}")
        print(f"  multipliers {[float(f'{v:.10g}') for v in lam[act]]}")
    c.close()


if __name__ == "__main__":
    main()
