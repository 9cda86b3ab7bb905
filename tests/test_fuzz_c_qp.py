"""The float32 constrained C reaches Python's active set and command on random reading sequences (issue 19).

Random reading sequences (random walks, held levels with noise, uniform noise, ramps between two
levels, noisy sines — the output bound ±θmax = 0.05 rad active most of the time) go open loop into
the Python constrained MPC (double DAQP) and the float32 and double exported C; every step the
commands agree within 1e-3·τmax and the QP's active set (multipliers above 1e-3 of ρ) is the same.
Before the fixes (DAQP's double-precision singularity tolerance in the float build, and x recovered
through the ρ-sized LDP) the float C was up to 0.34·τmax off; then up to 1.85e-3 τmax, from the
float observer and free response, whose rounding the law amplifies when the first output bound is
active (docs/export.md "The observer and the free response in double-float"). Quick profile in ``make test``; the
long one under ``CWSTAB_FUZZ=long`` (``make fuzz``).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects
from fuzz_support import LONG, record

from cwstab.config import Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP, daqp_matrices, daqp_vectors
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.verify.ctypes_controller import CompiledController

pytestmark = [pytest.mark.c, pytest.mark.slow]

N_SEQ = 300 if LONG else 10
LONG_SEED = 19  # the long profile's stream (fixed: a failure is a sequence index to reproduce)
N_STEPS = 200
TOL = 1e-3  # × τmax


def sequence(rng: np.random.Generator, kind: int, n: int = N_STEPS) -> np.ndarray:
    """One random reading sequence (rad) of the given kind (0–4)."""
    if kind == 0:
        return np.cumsum(rng.normal(0.0, 0.01, n))
    if kind == 1:
        lv = rng.uniform(-0.3, 0.3, 6)
        return np.repeat(lv, -(-n // 6))[:n] + rng.normal(0.0, 0.002, n)
    if kind == 2:
        return rng.uniform(-0.25, 0.25, n)
    if kind == 3:
        a, b = rng.uniform(0.0, 0.3, 2)
        ramp = np.concatenate([np.linspace(0.0, a, 30), np.linspace(a, b, 30), np.full(n - 60, b)])
        return ramp * rng.choice([-1.0, 1.0])
    amp = rng.uniform(0.02, 0.3)
    return amp * np.sin(np.arange(n) * rng.uniform(0.01, 0.3)) + rng.normal(0.0, 0.0017, n)


def nth_sequence(seed: int, index: int) -> np.ndarray:
    """Sequence ``index`` of the stream ``seed`` (kinds cycling 0–4), as the fuzz run that found it drew it."""
    rng = np.random.default_rng(seed)
    for i in range(index):
        sequence(rng, i % 5)
    return sequence(rng, index % 5)


FOUND = [(1, 84), (2, 59), (21, 184)]
"""Sequences the fuzz found: 1.02e-3 and 1.39e-3 τmax (float32 C vs Python) before the QP fixes, and
1.85e-3 (stream 21) before the double-float observer and free response (2/59 went to 1.7e-3 with
the observer alone); 1.2e-5, 2.7e-4, 3.2e-5 after."""


@pytest.fixture(scope="module")
def design() -> EstimationMPCDesign:
    return design_estimation_mpc(RollModel.nominal(), Settings())


@pytest.fixture(scope="module")
def libs(
    tmp_path_factory: pytest.TempPathFactory, design: EstimationMPCDesign, daqp_src: Path, daqp_objects: DaqpObjects
) -> dict[bool, Path]:
    out = {}
    for double in (False, True):
        d = tmp_path_factory.mktemp(f"qpfuzz-{'double' if double else 'float'}")
        (d / HEADER_NAME).write_text(render_gains_header(design, "test-digest", double=double))
        write_controller_sources(d, double=double)
        with daqp_objects.lock() as cache:
            out[double] = compile_shared(d, daqp_src, double=double, constrained=True, daqp_cache=cache)
    return out


def _multipliers(c: CompiledController, m: int) -> np.ndarray:
    lib = c._c.lib  # the test-only accessor, not part of the Controller protocol
    real = c._c.real
    buf = (real * m)()
    lib.cwstab_qp_multipliers.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
    lib.cwstab_qp_multipliers.restype = ctypes.c_int
    assert lib.cwstab_qp_multipliers(c._c._state, buf, m) == m
    return np.array(buf[:], dtype=float)


class _RecordingQP(DaqpQP):
    """The Python DAQP path, keeping the bounds of its last QP."""

    def solve(self, F: np.ndarray, tau_w_hat: float) -> np.ndarray | None:
        self.last_bounds = daqp_vectors(self.qp, F, tau_w_hat)[1:]
        return super().solve(F, tau_w_hat)


def _tight(design: EstimationMPCDesign, qp: _RecordingQP) -> set[int]:
    """Constraints within 1e-3 (their own units: τmax, θmax) of equality at Python's solution of this step."""
    x = np.asarray(qp._model.solve()[0], dtype=float)  # the same data again: the same solution
    bu, bl = qp.last_bounds
    _H, A = daqp_matrices(design.qp)
    ax = np.concatenate([x, A @ x])
    gap = np.minimum(np.abs(ax - bu), np.abs(ax - bl))
    return set(np.flatnonzero(gap <= 1e-3).tolist())


def _check(design: EstimationMPCDesign, lib: Path, ys: np.ndarray, what: str) -> float:
    qp = _RecordingQP(design.qp)
    py = EstimationMPC(design, qp)
    c = CompiledController(lib, design)
    m = design.qp.n_v + 3 * design.qp.n_c
    act_tol = 1e-3 * design.qp.rho
    worst = 0.0
    try:
        c.reset()
        for k, y in enumerate(ys):
            t_py, t_c = py.step(float(y)), c.step(float(y))
            err = abs(t_py - t_c) / design.tau_max
            worst = max(worst, err)
            assert err < TOL, f"{what} step {k}: Python {t_py:.4f}, C {t_c:.4f} N*m"
            lam_c = _multipliers(c, m)
            act_py = set(np.flatnonzero(np.abs(qp.last_lam) > act_tol).tolist())
            act_c = set(np.flatnonzero(np.abs(lam_c) > act_tol).tolist())
            if act_py != act_c:  # only a degenerate choice: every differing constraint is tight at Python's x
                tight = _tight(design, qp)
                odd = sorted((act_py ^ act_c) - tight)
                assert not odd, f"{what} step {k}: active sets {sorted(act_py)} vs {sorted(act_c)}; not tight: {odd}"
        assert c.qp_fallbacks == py.qp_fallbacks == 0
    finally:
        c.close()
    return worst


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_excursion_through_the_output_bound(libs: dict[bool, Path], design: EstimationMPCDesign, double: bool) -> None:
    """The issue's case: a 0.09 → 0.21 rad excursion (output bound 0.05 rad active, inputs saturated)."""
    ys = np.concatenate([np.full(10, 0.0), np.linspace(0.09, 0.21, 40), np.full(60, 0.21), np.linspace(0.21, 0.0, 40)])
    _check(design, libs[double], ys, "excursion")


@pytest.mark.parametrize(("seed", "index"), FOUND)
def test_sequences_the_fuzz_found(libs: dict[bool, Path], design: EstimationMPCDesign, seed: int, index: int) -> None:
    _check(design, libs[False], nth_sequence(seed, index), f"stream {seed} sequence {index}")


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_random_reading_sequences(libs: dict[bool, Path], design: EstimationMPCDesign, double: bool) -> None:
    rng = np.random.default_rng(LONG_SEED if LONG else 2)
    worst = 0.0
    for i in range(N_SEQ):
        ys = sequence(rng, i % 5)
        worst = max(worst, _check(design, libs[double], ys, f"sequence {i} (kind {i % 5})"))
        record("c_qp_sequence")
    print(f"\n{'double' if double else 'float32'}: {N_SEQ} sequences, max |tau_C - tau_Py| = {worst:.2e} tau_max")
