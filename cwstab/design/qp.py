"""The condensed, scaled QP of the constrained MPC (shared by the cvxpy, DAQP and C paths).

With ``v = w / τmax`` the free moves (``U = T w``, cwstab.design.mpc; without move blocking
v = U/τmax) and ``σ`` the output-bound slack in units of θmax, each step solves::

    minimise    ½ vᵀ Hn v + fnᵀ v + ρ Σ σ
    subject to  lb ≤ v ≤ ub,             lb = −1 + τ̂w/τmax,  ub = 1 + τ̂w/τmax
                −1 − σ ≤ Gn v + F[:nc]/θmax ≤ 1 + σ,   σ ≥ 0

on the first ``nc`` predicted outputs (``[mpc] constraint_horizon``; all Np by default). A block's
move is one value of U, so the input bounds on v are the bounds on U.

which is the MPC cost ``YᵀQcY + UᵀRcU`` divided by a constant ``c`` (so that ``max diag Hn = 1``),
with ``fn = f_map · F``. The input bounds keep the applied torque ``u − τ̂w`` within ±τmax; the
output bounds are soft with an exact L1 penalty, so the QP is always feasible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cwstab.config import MPCSettings
from cwstab.design.mpc import MPCDesign
from cwstab.validate import FloatArray


@dataclass(frozen=True, eq=False)
class QPData:
    """Condensed QP data (see module docstring); every array is dimensionless.

    Attributes
    ----------
    Hn : (nv, nv) array
        Scaled Hessian in the free moves.
    f_map : (nv, Np) array
        ``fn = f_map @ F`` with F in rad.
    Gn : (nc, nv) array
        Output map of the constrained outputs in units of θmax per unit of v.
    tau_max : float
        Input scale, N·m.
    theta_max : float
        Output bound, rad.
    rho : float
        Exact-penalty weight on the slack.
    cost_scale : float
        ``c``: the SI cost divided by c is the scaled cost.
    iter_cap : int
        DAQP iteration limit of one solve (the Python DAQP path and the C export); reaching it is a
        counted fallback to the saturated explicit law.
    v_scale : (nv,) array or None
        Optional diagonal scaling of the moves: the QP variable is ``v̄ = v / v_scale``. None (what
        :func:`build_qp` builds): no scaling. Scaling the blocked moves to a unit diagonal of Hn
        was measured and did not change the float32 C's agreement (docs/export.md), so design.json
        (which does not carry it) stays complete.
    """

    Hn: FloatArray
    f_map: FloatArray
    Gn: FloatArray
    tau_max: float
    theta_max: float
    rho: float
    cost_scale: float
    iter_cap: int = 10000
    v_scale: FloatArray | None = None

    @property
    def Np(self) -> int:
        """Prediction horizon (length of F), samples."""
        return int(self.f_map.shape[1])

    @property
    def n_v(self) -> int:
        """Free moves of the QP (length of v)."""
        return int(self.Hn.shape[0])

    @property
    def n_c(self) -> int:
        """Constrained predicted outputs (rows of Gn, slacks σ)."""
        return int(self.Gn.shape[0])

    def linear_term(self, F: FloatArray) -> FloatArray:
        """``fn`` for a free response F (rad)."""
        return self.f_map @ F

    def scaled_output(self, F: FloatArray) -> FloatArray:
        """``F[:nc]/θmax``: the free response of the constrained outputs in units of θmax."""
        return np.asarray(F, dtype=np.float64)[: self.n_c] / self.theta_max

    @property
    def scale(self) -> FloatArray:
        """``v_scale`` (ones when None)."""
        return np.ones(self.n_v) if self.v_scale is None else np.asarray(self.v_scale, dtype=float)

    def input_bounds(self, tau_w_hat: float) -> tuple[FloatArray, FloatArray]:
        """Bounds on the QP variable v̄ that keep every move ``u − τ̂w`` within ±τmax: ``(lb, ub) / v_scale``."""
        s = tau_w_hat / self.tau_max
        d = self.scale
        return (-1.0 + s) / d, (1.0 + s) / d

    def moves(self, vbar: FloatArray) -> FloatArray:
        """The moves (N·m) of a QP solution ``v̄``: ``τmax · v_scale · v̄``."""
        return np.asarray(vbar, dtype=np.float64)[: self.n_v] * self.scale * self.tau_max


def build_qp(mpc: MPCDesign, settings: MPCSettings, tau_max: float) -> QPData:
    """Scale the MPC problem into :class:`QPData`."""
    H2 = 2.0 * tau_max**2 * mpc.H  # Hessian of the cost in v
    c = float(np.max(np.diag(H2)))
    Hn = H2 / c
    Hn = 0.5 * (Hn + Hn.T)
    GT = mpc.GT
    f_map = (2.0 * tau_max / c) * (GT.T * mpc.Qc)
    Gn = GT[: settings.n_constrained] * (tau_max / settings.theta_max_rad)
    return QPData(
        Hn=Hn,
        f_map=f_map,
        Gn=Gn,
        tau_max=tau_max,
        theta_max=settings.theta_max_rad,
        rho=settings.slack_penalty,
        cost_scale=c,
        iter_cap=settings.qp_iter_cap,
    )
