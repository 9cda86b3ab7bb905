"""Why the float32 C differed from the float64 Python by 1.08e-3 τmax on the blocked stress design (docs/export.md).

Run: ``.venv/bin/python bench/float32_case.py`` (needs ``make daqp``; ≈ 15 s). For the slack penalty
of before (``[mpc] slack_penalty = 1e4``) and the default now, on ``wind_profile`` (noise seeds 0,
1): the largest |τ_C − τ_Py| and where; the sensitivity of the double QP at that step to
float32-sized perturbations of its data; the active set and the multipliers there.

``.venv/bin/python bench/float32_case.py fuzz SEED INDEX ...`` (≈ 5 s a sequence): a reading
sequence of ``tests/test_fuzz_c_qp.py`` (stream SEED, sequence INDEX), default design: the float32
C's largest |τ_C − τ_Py|; at that step, the double QP solved on the C's own data (its state's z),
which splits the error into the QP data's and the float solve's; and how far Python's own command
moves when its readings are rounded to float32 or perturbed by 1e-10 and 1e-9 relative — the
float32 limit of the law on that sequence (docs/export.md).
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import daqp
import numpy as np

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP, daqp_matrices, daqp_vectors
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


HERE = Path(__file__).parent


def _standalone(exe: Path, H: np.ndarray, A: np.ndarray, vecs: Sequence[tuple[np.ndarray, ...]]) -> np.ndarray:
    """Rows (exitflag, iterations, x, lam) of ``bench/daqp_qp_seq.c`` on the QP sequence ``vecs``."""
    n, m = H.shape[0], H.shape[0] + A.shape[0]

    def g(a: np.ndarray) -> str:
        return " ".join(f"{v:.17g}" for v in np.ravel(a))

    text = "\n".join([f"{n} {m} {n} {len(vecs)}", g(H), g(A), *(g(v) for vec in vecs for v in vec)])
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    return np.array([[float(t) for t in line.split()] for line in out.splitlines() if line.strip()])


def _compile(tmp: Path, single: bool) -> Path:
    csrc = require_daqp_sources(None)
    exe = tmp / ("qp_float" if single else "qp_double")
    flags = ["-DDAQP_SINGLE_PRECISION", "-fsingle-precision-constant", "-include"] if single else []
    if single:
        flags.append(str(Path(__file__).parents[1] / "cwstab/export/templates/cwstab_daqp_float.h"))
    src = [str(p) for p in sorted((csrc / "src").glob("*.c"))]
    cmd = ["gcc", "-O2", "-std=c99", *flags, "-I", str(csrc / "include"), str(HERE / "daqp_qp_seq.c"), *src]
    subprocess.run([*cmd, "-lm", "-o", str(exe)], check=True)
    return exe


def main() -> None:
    base = Settings()
    for rho in (1e4, base.mpc.slack_penalty):
        print(f"--- slack_penalty {rho:g}")
        case(replace(base, mpc=replace(base.mpc, r_torque=0.1, theta_max_rad=0.005, slack_penalty=rho)))
    print("--- is the penalty still exact? closed loops (Python, DAQP, double) at 1e4 vs the default, every scenario")
    for name, extra in (("default", {}), ("stress", {"blocks": (), "constraint_horizon": 0}), ("stress blocked", {})):
        stress = {} if name == "default" else {"r_torque": 0.1, "theta_max_rad": 0.005}
        worst = 0.0
        for sc in select_scenarios(base):
            taus = []
            for rho in (1e4, base.mpc.slack_penalty):
                s = replace(base, mpc=replace(base.mpc, slack_penalty=rho, **stress, **extra))  # type: ignore[arg-type]
                d = design_estimation_mpc(RollModel.nominal(), s)
                taus.append(simulate(EstimationMPC(d, DaqpQP(d.qp)), make_plant(d.model, s, d.Ts), sc, s).tau_cmd)
            worst = max(worst, float(np.max(np.abs(taus[0] - taus[1]))) / base.wing.tau_max_Nm)
        print(f"  {name}: max |tau(1e4) - tau({base.mpc.slack_penalty:g})| = {worst:.2g} tau_max")


def case(s0: Settings) -> None:
    """Run the blocked stress design ``s0`` in Python and in the float32 C; print where and why they differ."""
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
        if seed == 0:  # the same QP sequence in a stand-alone DAQP, float and double
            vecs = [daqp_vectors(d.qp, Fk, float(tk)) for Fk, tk in rec.log]
            rf, rd = (_standalone(_compile(tmp, single), H, A, vecs) for single in (True, False))
            n = H.shape[0]
            row = C @ rf[k, 2 : 2 + n] - vecs[k][1]
            act_f = np.flatnonzero(rf[k, 2 + n :] != 0).tolist()
            print(
                f"  stand-alone DAQP: max |x0 float - x0 double| {np.max(np.abs(rf[:, 2] - rd[:, 2])):.3g} over "
                f"{len(vecs)} QPs; at t = {k * d.Ts:.1f} s float active rows {act_f}, its largest violation of "
                f"an upper bound {row.max():.2g} (units of theta_max)"
            )
    c.close()


def fuzz_case(seed: int, index: int, lib: Path) -> None:
    """Where the float32 C and Python part on fuzz sequence ``index`` of stream ``seed``, and why."""
    import ctypes
    import sys

    sys.path.insert(0, str(HERE.parent / "tests"))
    from test_fuzz_c_qp import nth_sequence  # type: ignore[import-not-found]  # tests/ is not a package

    d = design_estimation_mpc(RollModel.nominal(), Settings())
    ys = nth_sequence(seed, index)
    c = CController(lib)
    nz = d.mpc.Phi.shape[1] + 1  # z = (θ̂, θ̂', buffer, τf): the default design's constant wind model
    nx, nb = 3, d.mpc.Phi.shape[1] - 2
    z_at = nx + nb + 1  # the state's first fields: xh[3], buf[NB], tau_f, z[NZ] (cwstab_controller.h)
    real = ctypes.cast(c._state, ctypes.POINTER(ctypes.c_float))
    py, tau_c, tau_py, zs = EstimationMPC(d, DaqpQP(d.qp)), [], [], []
    c.reset()
    for y in ys:
        tau_py.append(py.step(float(y)))
        tau_c.append(c.step(float(y)))
        zs.append(np.array([real[z_at + j] for j in range(nz)], dtype=float))
    e = np.abs(np.array(tau_c) - np.array(tau_py)) / d.tau_max
    k = int(np.argmax(e))
    z = zs[k]
    F = d.mpc.Phi @ z[:-1] + d.mpc.gamma * z[-1]
    U = DaqpQP(d.qp).solve(F, float(z[-1]))
    assert U is not None
    qp_err = abs(U[0] - z[-1] - tau_c[k]) / d.tau_max
    first = np.flatnonzero(e > 1e-4)[:1].tolist()
    print(f"stream {seed} sequence {index}: max |tau_C - tau_Py| {e.max():.3g} tau_max at step {k} (> 1e-4: {first})")
    print(f"  the double QP on the C's own data at that step: {qp_err:.2g} tau_max from the C's command")
    gain = 1 / (d.qp.theta_max * d.qp.Gn[0, 0])
    print(f"  dU0/dF0 with the first output bound active: 1/(theta_max Gn[0][0]) = {gain:.0f} tau_max/rad")

    def run(y: np.ndarray) -> np.ndarray:
        ctrl = EstimationMPC(d, DaqpQP(d.qp))
        return np.array([ctrl.step(float(v)) for v in y])

    base = run(ys)
    d32 = np.max(np.abs(run(ys.astype(np.float32).astype(float)) - base)) / d.tau_max
    rng = np.random.default_rng(0)

    def moved(r: float) -> float:
        return max(float(np.max(np.abs(run(ys * (1 + rng.normal(0, r, ys.size))) - base))) for _ in range(5))

    rel = {r: moved(r) for r in (1e-10, 1e-9)}
    print(
        f"  Python's own command, readings rounded to float32: moves by {d32:.3g} tau_max; x (1 + N(0, 1e-10)): "
        f"{rel[1e-10] / d.tau_max:.3g}; x (1 + N(0, 1e-9)): {rel[1e-9] / d.tau_max:.3g} (max of 5 draws)"
    )
    c.close()


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["fuzz"]:
        out = Path(tempfile.mkdtemp())
        design = design_estimation_mpc(RollModel.nominal(), Settings())
        (out / HEADER_NAME).write_text(render_gains_header(design, "x", double=False))
        write_controller_sources(out, double=False)
        so = compile_shared(out, require_daqp_sources(None), double=False, constrained=True)
        for s, i in zip(sys.argv[2::2], sys.argv[3::2], strict=True):
            fuzz_case(int(s), int(i), so)
    else:
        main()
