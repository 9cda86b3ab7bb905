"""The constrained MPC's QP solved with DAQP (dual active-set), the fast path next to cvxpy.

The condensed QP of :mod:`cwstab.design.qp` is handed to DAQP with the slack as explicit
variables, ``x = (v, σ)`` (``n = nv + nc``: the free moves and one slack per constrained output),
exactly as the cvxpy problem of :mod:`cwstab.controllers.mpc.qp_cvxpy` states it and as the exported
C controller sets it up::

    minimise    ½ xᵀ blkdiag(Hn, I) x + (fn, ρ·1)ᵀ x
    subject to  lb ≤ v ≤ ub,   0 ≤ σ                      (nv + nc simple bounds)
                Gn v − σ ≤ 1 − F[:nc]/θmax                  (nc general rows)
                Gn v + σ ≥ −1 − F[:nc]/θmax                 (nc general rows)

DAQP's ``A`` holds the 2 nc general rows ``[[Gn, −I], [Gn, I]]``; the bound vectors are
``[v bounds, σ bounds, first rows, second rows]`` with ±1e30 (DAQP's infinity) for the open sides.
One :class:`daqp.Model` is set up once; each step updates ``f`` and the bounds and re-solves,
warm-started from the previous working set (the same sequence of calls as the C controller),
with the iteration cap ``QPData.iter_cap`` (reaching it is a failure: a counted fallback).
"""

from __future__ import annotations

import daqp
import numpy as np

from cwstab.design.qp import QPData
from cwstab.errors import SolverError
from cwstab.validate import FloatArray

DAQP_INF = 1e30
"""DAQP's infinity (``DAQP_INF`` in its C sources): a bound at or beyond it is open."""


def daqp_matrices(qp: QPData) -> tuple[FloatArray, FloatArray]:
    """``(H, A)`` of the explicit-slack QP: ``blkdiag(Hn, I)`` and ``[[Gn, −I], [Gn, I]]``."""
    nv, nc = qp.n_v, qp.n_c
    H = np.zeros((nv + nc, nv + nc))
    H[:nv, :nv] = qp.Hn
    H[nv:, nv:] = np.eye(nc)
    eye = np.eye(nc)
    A = np.block([[qp.Gn, -eye], [qp.Gn, eye]])
    return H, A


def daqp_vectors(qp: QPData, F: FloatArray, tau_w_hat: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(f, bupper, blower)`` for free response ``F`` (rad) and wind estimate ``tau_w_hat`` (N·m)."""
    _nv, nc = qp.n_v, qp.n_c
    Fn = qp.scaled_output(F)
    lb, ub = qp.input_bounds(tau_w_hat)
    f = np.concatenate([qp.linear_term(F), np.full(nc, qp.rho)])
    inf = np.full(nc, DAQP_INF)
    bupper = np.concatenate([ub, inf, 1.0 - Fn, inf])
    blower = np.concatenate([lb, np.zeros(nc), -inf, -1.0 - Fn])
    return f, bupper, blower


class DaqpQP:
    """Solve the condensed QP with the ``daqp`` Python package (warm-started workspace).

    Parameters
    ----------
    qp : QPData
        The scaled QP data.

    Raises
    ------
    SolverError
        DAQP refuses the set-up (the Hessian is not positive definite).
    """

    def __init__(self, qp: QPData) -> None:
        self.qp = qp
        self._H, self._A = daqp_matrices(qp)
        f, bu, bl = daqp_vectors(qp, np.zeros(qp.Np), 0.0)
        self._model = daqp.Model()
        self._model.settings = {"iter_limit": int(qp.iter_cap)}
        flag, _ = self._model.setup(self._H, f, self._A, bu, bl)
        if flag < 0:
            raise SolverError(f"daqp: set-up of the MPC QP failed (exit flag {flag})")
        self.last_exitflag = 0
        self.last_iterations = 0
        self.last_lam: FloatArray = np.zeros(qp.n_v + 3 * qp.n_c)
        """Multipliers of the last solve, in the bound order of :func:`daqp_vectors` (nonzero = active)."""

    def solve(self, F: FloatArray, tau_w_hat: float) -> FloatArray | None:
        """Optimal U (N·m) for free response ``F`` (rad) and wind estimate (N·m); None on failure."""
        f, bu, bl = daqp_vectors(self.qp, F, tau_w_hat)
        if self._model.update(f=f, bupper=bu, blower=bl) < 0:
            self.last_exitflag = -100
            return None
        x, _fval, exitflag, info = self._model.solve()
        self.last_exitflag = int(exitflag)
        self.last_iterations = int(info["iterations"])
        self.last_lam = np.asarray(info["lam"], dtype=float)
        if exitflag <= 0 or not np.all(np.isfinite(x)):
            return None
        return self.qp.moves(x)
