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
from cwstab.design.loop import closed_loop as loop_of
from cwstab.design.loop import mpc_realisation, plant_from_discrete
from cwstab.realisation import command_buffer, commands_read, interconnect


def closed_loop(design: EstimationMPCDesign) -> control.StateSpace:
    """Nominal closed loop: input ``tau_w`` (N·m); outputs ``theta`` (rad) and ``tau_m`` (N·m); ``dt = Ts``.

    The state is ``s = (θ, θ', τm(k−1 … k−n), θ̂, θ̂', τ̂w, τf)`` of :mod:`cwstab.design.loop`.
    """
    ctrl = mpc_realisation(design)
    loop = loop_of(ctrl, plant_from_discrete(design.dm, commands_read(ctrl)))
    return control.ss(
        loop.A[0], loop.B[0][:, :1], loop.C, loop.D[:, :1], dt=design.Ts, inputs=["tau_w"],
        outputs=list(loop.outputs), states=list(loop.states),
    )  # fmt: skip


def controller(design: EstimationMPCDesign) -> control.StateSpace:
    """The unconstrained controller alone: input θ (rad), output τm (N·m); state ``(τm buffer, x̂, τf)``."""
    ctrl = mpc_realisation(design)
    own = interconnect([command_buffer(commands_read(ctrl), design.Ts), ctrl], inputs=["theta"], outputs=["tau_m"])
    return own.to_control()


def plant(design: EstimationMPCDesign) -> control.StateSpace:
    """The design model with its input delay: input τm (N·m), output θ (rad); state ``(θ, θ', τm buffer)``."""
    Az, Bz, _Ez, Cz = design.dm.delay_chain()
    return control.ss(Az, Bz[:, None], Cz, np.zeros((1, 1)), dt=design.Ts)


def loop_gain(design: EstimationMPCDesign) -> control.StateSpace:
    """``L(z) = −C(z) P(z)``: the loop broken at the plant input, negative-feedback convention."""
    return -control.series(plant(design), controller(design))
