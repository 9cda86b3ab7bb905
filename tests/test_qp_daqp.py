"""The DAQP QP path gives the QP's optimum on every step of closed-loop runs (cvxpy's, or the exact explicit one)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_cvxpy import CvxpyQP
from cwstab.controllers.mpc.qp_daqp import DAQP_INF, DaqpQP, daqp_matrices, daqp_vectors
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios
from cwstab.validate import FloatArray

TOL = 1e-5  # × τmax
TOL_EXPLICIT = 1e-9  # × τmax: against the exact unconstrained optimum (no solver tolerance; 1e-5 against cvxpy)
BASE_CROP_S = 30.0
"""The default design's runs are cut to their first 30 s: each keeps its first edges (the steps at 10 s, the square
gust's at 15 s, the wind's changes at 5 and 25 s, the faults at 12 and 20 s, the whole cosine gust) and the
response to them; the settled tails held only unconstrained steps (6 of the 7 whole runs have no active
constraint at all: 5006 of the 6710 compared steps), the bounds bind in the stress runs, kept whole."""


CVXPY_EVERY = 10
"""Steps whose QP has its unconstrained optimum inside the constraints are checked against that optimum (the
exact answer, one linear solve) and every tenth of them against cvxpy too; every other step against cvxpy."""


class _Both:
    """Drives the loop with DAQP and checks each step's answer against the QP's optimum.

    The optimum: where the unconstrained minimiser ``v* = −Hn⁻¹ fn`` (slacks 0) meets every input and output
    bound, it is the QP's unique optimum (strictly convex, the KKT conditions hold with the slacks' bounds
    active), so the reference is ``v*`` itself; elsewhere, and on every :data:`CVXPY_EVERY`-th such step, the
    cvxpy solution. A DAQP answer that ignores a bound fails on the cvxpy steps; one that moves off the
    explicit optimum fails on the others (cvxpy on all 3810 steps: the module 12.4 s CPU; 618 of them: 4.1 s)."""

    def __init__(self, design: EstimationMPCDesign) -> None:
        self.daqp = DaqpQP(design.qp)
        self.ref = CvxpyQP(design.qp)
        self.Hn_inv = np.linalg.inv(design.qp.Hn)
        self.inside = 0
        self.by_cvxpy = 0
        self.worst_inside = 0.0
        # the unconstrained optimum of the moves: the first sample of each block of U = K_full F
        self.K = design.mpc.K_full[np.argmax(design.mpc.blocking, axis=0)]
        self.qp = design.qp
        self.worst = 0.0
        self.steps = 0
        self.active = 0
        self.output_active = 0

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        U = self.daqp.solve(F, tau_w_hat)
        assert U is not None
        qp = self.qp
        v = -self.Hn_inv @ qp.linear_term(F)
        lb, ub = qp.input_bounds(tau_w_hat)
        y = qp.Gn @ v + qp.scaled_output(F)
        inside = bool(np.all(v >= lb) and np.all(v <= ub) and np.all(np.abs(y) <= 1.0))
        if inside:
            self.inside += 1
            self.worst_inside = max(self.worst_inside, float(np.max(np.abs(U - qp.moves(v)))))
        if not inside or self.inside % CVXPY_EVERY == 1:
            R = self.ref.solve(F, tau_w_hat)
            assert R is not None
            self.by_cvxpy += 1
            self.worst = max(self.worst, float(np.max(np.abs(U - R))))
        self.steps += 1
        nv, nc = self.qp.n_v, self.qp.n_c
        self.output_active += int(np.any(self.daqp.last_lam[nv + nc :] != 0.0))  # a soft output bound binds
        if np.max(np.abs(U - self.K @ F)) > 1e-6 * self.qp.tau_max:
            self.active += 1  # a constraint changed the optimum
            s = tau_w_hat / self.qp.tau_max
            v = U / self.qp.tau_max  # every move within the input bounds
            assert np.all(v >= -1.0 + s - 1e-6)
            assert np.all(v <= 1.0 + s + 1e-6)
        return U


@pytest.fixture(scope="module")
def design() -> EstimationMPCDesign:
    return design_estimation_mpc(RollModel.nominal(), Settings())


@pytest.mark.slow
def test_daqp_agrees_with_cvxpy_on_every_step() -> None:
    """Default settings on every scenario, plus a stress design (r_torque 0.1, θmax 0.005 rad) where bounds bind."""
    base = Settings()
    stress = replace(base, mpc=replace(base.mpc, r_torque=0.1, theta_max_rad=0.005))
    cases = [(base, replace(sc, duration_s=min(sc.duration_s, BASE_CROP_S)), 0) for sc in select_scenarios(base)]
    cases += [(stress, sc, 1) for sc in select_scenarios(stress, ["step_30lb", "cosine_gust", "step_25lb"])]
    worst, worst_inside, steps, active, out_active, inside, by_cvxpy = 0.0, 0.0, 0, 0, 0, 0, 0
    designs = {}
    for s0, sc, seed in cases:
        key = id(s0)
        if key not in designs:
            designs[key] = design_estimation_mpc(RollModel.nominal(), s0)
        design = designs[key]
        s = replace(s0, noise=replace(s0.noise, seed=seed))
        both = _Both(design)
        r = simulate(EstimationMPC(design, both), make_plant(design.model, s, design.Ts), sc, s)
        assert r.qp_fallbacks == 0
        worst = max(worst, both.worst / design.tau_max)
        worst_inside = max(worst_inside, both.worst_inside / design.tau_max)
        steps, active, out_active = steps + both.steps, active + both.active, out_active + both.output_active
        inside, by_cvxpy = inside + both.inside, by_cvxpy + both.by_cvxpy
    print(
        f"\nmax |U_daqp - U_cvxpy| = {worst:.3e}, |U_daqp - U_explicit| = {worst_inside:.3e} tau_max "
        f"over {steps} steps "
        f"({active} with an active constraint, {out_active} with an active output bound; "
        f"{inside} with the unconstrained optimum inside the bounds, {by_cvxpy} solved by cvxpy)"
    )
    assert steps > 3500  # 2107 of the default design, 1703 of the stress one
    assert active > 100  # the comparison covers constrained steps, not only the explicit law
    assert out_active > 0
    assert by_cvxpy >= steps - inside + inside // CVXPY_EVERY  # every step outside, a tenth of those inside
    assert inside > steps // 2  # the explicit reference covers most steps, the cvxpy one the constrained ones
    assert worst < TOL
    assert worst_inside < TOL_EXPLICIT


def test_explicit_slack_layout(design: EstimationMPCDesign) -> None:
    qp = design.qp
    nv, nc = qp.n_v, qp.n_c
    n = nv + nc
    H, A = daqp_matrices(qp)
    assert H.shape == (n, n)
    assert A.shape == (2 * nc, n)
    np.testing.assert_array_equal(H[nv:, nv:], np.eye(nc))
    np.testing.assert_array_equal(A[:nc, nv:], -np.eye(nc))
    F = np.linspace(-0.1, 0.1, qp.Np)
    f, bu, bl = daqp_vectors(qp, F, 200.0)
    np.testing.assert_allclose(f[:nv], qp.f_map @ F)
    assert np.all(f[nv:] == qp.rho)
    lb, ub = qp.input_bounds(200.0)
    np.testing.assert_array_equal(bu[:nv], ub)
    np.testing.assert_array_equal(bl[:nv], lb)
    np.testing.assert_allclose(ub * qp.scale, 1.0 + 200.0 / qp.tau_max)  # bounds on v̄ = v / v_scale
    assert np.all(bl[nv:n] == 0.0)
    assert np.all(bu[nv:n] == DAQP_INF)
    np.testing.assert_allclose(bu[n : n + nc], 1 - F[:nc] / qp.theta_max)
    np.testing.assert_allclose(bl[n + nc :], -1 - F[:nc] / qp.theta_max)


def test_soft_output_bound_is_exact(design: EstimationMPCDesign) -> None:
    """A free response far past θmax: the optimum meets the output bound where it can (σ = 0)."""
    qp = design.qp
    F = np.full(qp.Np, 2.0 * qp.theta_max)
    U = DaqpQP(qp).solve(F, 0.0)
    R = CvxpyQP(qp).solve(F, 0.0)
    assert U is not None
    assert R is not None
    assert np.max(np.abs(U - R)) < TOL * qp.tau_max
    y = qp.Gn @ (U / (qp.tau_max * qp.scale)) + qp.scaled_output(F)  # the constrained outputs
    assert np.max(y) <= 1.0 + 1e-6 or np.allclose(U, -qp.tau_max)  # bound met, or all torque spent


def test_factory_selects_daqp() -> None:
    s = Settings()
    s = replace(s, mpc=replace(s.mpc, qp_backend="daqp"))
    ctrl = build_controllers(RollModel.nominal(), s, ["mpc_constrained"])["mpc_constrained"]
    assert isinstance(ctrl, EstimationMPC)
    assert isinstance(ctrl.qp, DaqpQP)
    assert np.isfinite(ctrl.step(0.01))
