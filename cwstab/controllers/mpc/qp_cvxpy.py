"""The constrained MPC's QP as one parametrised cvxpy problem (DPP), built once, warm-started."""

from __future__ import annotations

import warnings

import cvxpy as cp

from cwstab.design.qp import QPData
from cwstab.errors import SolverError
from cwstab.validate import FloatArray

_OK = {cp.OPTIMAL}


class CvxpyQP:
    """Solve the condensed QP of :mod:`cwstab.design.qp` with OSQP through cvxpy.

    The problem is compiled once: the linear term, the scaled free response and the two input
    bounds are cvxpy Parameters, so each step only updates values and re-solves with a warm start.

    Parameters
    ----------
    qp : QPData
        The scaled QP data.
    solver : str
        The solver cvxpy hands the problem to: ``"CLARABEL"`` (default; interior point; with
        the settings below within 1e-7·τmax of DAQP's active-set optimum on the compare runs) or
        ``"OSQP"`` (ADMM, warm-started; measured only ~1e-3 relative on this problem
        even at tight tolerances, so it is not the reference).
    tol : float
        Solver tolerance.

    Notes
    -----
    The slack carries the exact L1 penalty ``ρ Σσ`` plus ``½ Σσ²``; the quadratic part keeps the
    Hessian positive definite (active-set and polishing steps need it) and does not change the
    exactness of the penalty, since it only adds to it.
    """

    def __init__(self, qp: QPData, solver: str = "CLARABEL", tol: float = 1e-12) -> None:
        self.qp = qp
        self._v = cp.Variable(qp.n_v, name="v")
        self._s = cp.Variable(qp.n_c, nonneg=True, name="slack")
        self._f = cp.Parameter(qp.n_v, name="f")
        self._Fn = cp.Parameter(qp.n_c, name="F_scaled")
        self._lb = cp.Parameter(qp.n_v, name="lb")
        self._ub = cp.Parameter(qp.n_v, name="ub")
        y = qp.Gn @ self._v + self._Fn
        objective = (
            0.5 * cp.quad_form(self._v, cp.psd_wrap(qp.Hn))
            + self._f @ self._v
            + qp.rho * cp.sum(self._s)
            + 0.5 * cp.sum_squares(self._s)
        )
        constraints = [self._v >= self._lb, self._v <= self._ub, y <= 1 + self._s, y >= -1 - self._s]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - a construction bug, not user input
            raise SolverError("internal: the MPC QP is not DPP")
        self._opts: dict[str, object]
        if solver == "OSQP":
            self._opts = {
                "solver": cp.OSQP,
                "warm_start": True,
                "eps_abs": tol,
                "eps_rel": tol,
                "polish": True,
                "max_iter": 100000,
            }
        elif solver == "CLARABEL":
            self._opts = {
                "solver": cp.CLARABEL,
                "warm_start": True,
                "tol_gap_abs": tol,
                "tol_gap_rel": tol,
                "tol_feas": tol,
                # Clarabel's default KKT regularisation (1e-8) and refinement (1e-12) left U off the
                # active-set (DAQP) optimum by up to 1e-3·τmax on flat directions; these bring it to <1e-7.
                "static_regularization_constant": 1e-12,
                "iterative_refinement_reltol": 1e-14,
                "iterative_refinement_abstol": 1e-14,
            }
        else:
            raise SolverError(f"mpc.cvxpy_solver: expected 'CLARABEL' or 'OSQP', got {solver!r}")

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        """Optimal U (N·m) for free response ``F`` (rad) and wind estimate (N·m); None on failure."""
        self._f.value = self.qp.linear_term(F)
        self._Fn.value = self.qp.scaled_output(F)
        lb, ub = self.qp.input_bounds(tau_w_hat)
        self._lb.value = lb
        self._ub.value = ub
        try:
            with warnings.catch_warnings():
                # an inaccurate solve is reported through the status and counted as a fallback
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(**self._opts)
        except cp.error.SolverError:
            return None
        if self.problem.status not in _OK or self._v.value is None:
            return None
        return self.qp.moves(self._v.value)
