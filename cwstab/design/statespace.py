"""The design's linear loop as python-control systems, for users who want the classical tools.

:func:`closed_loop` is the nominal closed loop of :mod:`cwstab.design.loop` (plant, delay chain,
observer, wind filter, unconstrained MPC; no saturation) as a discrete :class:`control.StateSpace`
with the wind torque as input. :func:`loop_gain` breaks that loop at the plant input (negative-feedback
convention ``L = −C(z) P(z)``), so ``control.stability_margins(loop_gain(design))`` gives the classical
gain margins; the review's :func:`cwstab.design.review.gain_margins` finds the same factors by
scanning eigenvalues (a test cross-checks them).
"""

from __future__ import annotations

import control
import numpy as np

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import loop_matrices, loop_structure, plant_from_discrete, wind_input


def closed_loop(design: EstimationMPCDesign) -> control.StateSpace:
    """Nominal closed loop: input τw (N·m); outputs θ (rad) and the command τm (N·m); ``dt = Ts``.

    The state is ``s = (θ, θ', τm(k−1 … k−n), θ̂, θ̂', τ̂w, τf)`` of :mod:`cwstab.design.loop`.
    """
    ls = loop_structure(design)
    plants = plant_from_discrete(design.dm, ls.n)
    M = loop_matrices(ls, plants)[0]
    E = wind_input(ls, plants)[0]
    C = np.zeros((2, ls.m))
    C[0, 0] = 1.0
    C[1] = ls.r
    return control.ss(M, E[:, None], C, np.zeros((2, 1)), dt=design.Ts)


def controller(design: EstimationMPCDesign) -> control.StateSpace:
    """The unconstrained controller alone: input θ (rad), output τm (N·m); state ``(τm buffer, x̂, τf)``."""
    ls = loop_structure(design)
    A = ls.base[2:, 2:]
    B = ls.base[2:, :1]
    return control.ss(A, B, ls.r[None, 2:], np.zeros((1, 1)), dt=design.Ts)


def plant(design: EstimationMPCDesign) -> control.StateSpace:
    """The design model with its input delay: input τm (N·m), output θ (rad); state ``(θ, θ', τm buffer)``."""
    Az, Bz, _Ez, Cz = design.dm.delay_chain()
    return control.ss(Az, Bz[:, None], Cz, np.zeros((1, 1)), dt=design.Ts)


def loop_gain(design: EstimationMPCDesign) -> control.StateSpace:
    """``L(z) = −C(z) P(z)``: the loop broken at the plant input, negative-feedback convention."""
    return -control.series(plant(design), controller(design))
