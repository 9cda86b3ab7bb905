"""The condensed, scaled QP of the constrained MPC (shared by the cvxpy, DAQP and C paths).

With ``v = U / τmax`` and ``σ`` the output-bound slack in units of θmax, each step solves::

    minimise    ½ vᵀ Hn v + fnᵀ v + ρ Σ σ
    subject to  lb ≤ v ≤ ub,             lb = −1 + τ̂w/τmax,  ub = 1 + τ̂w/τmax
                −1 − σ ≤ Gn v + F/θmax ≤ 1 + σ,   σ ≥ 0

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
    Hn : (Np, Np) array
        Scaled Hessian.
    f_map : (Np, Np) array
        ``fn = f_map @ F`` with F in rad.
    Gn : (Np, Np) array
        Output map in units of θmax per unit of v.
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
    """

    Hn: FloatArray
    f_map: FloatArray
    Gn: FloatArray
    tau_max: float
    theta_max: float
    rho: float
    cost_scale: float
    iter_cap: int = 10000

    @property
    def Np(self) -> int:
        """Horizon length."""
        return int(self.Hn.shape[0])

    def linear_term(self, F: FloatArray) -> FloatArray:
        """``fn`` for a free response F (rad)."""
        return self.f_map @ F

    def input_bounds(self, tau_w_hat: float) -> tuple[float, float]:
        """Scaled bounds on v that keep ``u − τ̂w`` within ±τmax."""
        s = tau_w_hat / self.tau_max
        return -1.0 + s, 1.0 + s


def build_qp(mpc: MPCDesign, settings: MPCSettings, tau_max: float) -> QPData:
    """Scale the MPC problem into :class:`QPData`."""
    H2 = 2.0 * tau_max**2 * mpc.H  # Hessian of the cost in v
    c = float(np.max(np.diag(H2)))
    Hn = H2 / c
    Hn = 0.5 * (Hn + Hn.T)
    f_map = (2.0 * tau_max / c) * (mpc.G.T * mpc.Qc)
    Gn = mpc.G * (tau_max / settings.theta_max_rad)
    return QPData(
        Hn=Hn,
        f_map=f_map,
        Gn=Gn,
        tau_max=tau_max,
        theta_max=settings.theta_max_rad,
        rho=settings.slack_penalty,
        cost_scale=c,
    )
