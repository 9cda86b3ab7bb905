"""Every list of choices cwstab offers, each declared once (the bottom floor: imports nothing of cwstab's but errors).

A registry is a tuple of :class:`Choice` (name + one-line description). The implementations live
in the package that owns them and are looked up by name there (``design_observer``,
``make_qp_solver``, ``make_plant``, ``scenario_from_table``, the firmware build); a test checks that
every registered name has an implementation and every implementation a name. The CLI choices, the
config validation and the help texts read these tuples. Controllers are registered one floor up,
in :mod:`cwstab.controllers.registry`, because their entries carry the builder function.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Param:
    """A numeric setting a choice brings with it (``[observer] <name>`` of a wind-torque structure).

    The config accepts, validates and stores it, the plant-scaled defaults scale it, design.json and the review
    name it, all from this declaration (docs/architecture.md, "Estimator structures").

    Attributes
    ----------
    name : str
        The key, in the choice's section (``observer.<name>``).
    default : float
        Its value on the paper's wing (and in code-built settings).
    unit : str
        Its unit (``"s"``).
    low, high : float
        Its range (inclusive; cwstab.validate.check_scalar).
    label : str
        Its words in the design review (``"rate persistence"``).
    per_T : float or None
        Its plant-scaled default in multiples of the plant's time constant T (docs/design.md); None: not scaled.
    """

    name: str
    default: float
    unit: str
    low: float
    high: float
    label: str
    per_T: float | None = None


@dataclass(frozen=True)
class Choice:
    """One registered choice.

    Attributes
    ----------
    name : str
        The identifier used in configs, options and files.
    description : str
        One line for help texts and docs.
    params : tuple of Param
        The settings the choice brings (a wind-torque structure's); not part of its equality.
    """

    name: str
    description: str
    params: tuple[Param, ...] = field(default=(), compare=False)


def names(registry: Sequence[Choice]) -> tuple[str, ...]:
    """The names of a registry, in declaration order."""
    return tuple(c.name for c in registry)


def help_list(registry: Sequence[Choice]) -> str:
    """``"a, b or c"`` for an option's help text."""
    n = names(registry)
    return n[0] if len(n) == 1 else ", ".join(n[:-1]) + " or " + n[-1]


OBSERVERS: tuple[Choice, ...] = (
    Choice("place", "pole placement of A_a − L C_a (observer.poles)"),
    Choice("kalman", "steady-state Kalman predictor gain from the DARE (observer.Q, observer.R)"),
)
"""Disturbance-observer gain designs (``[observer] method``; :func:`cwstab.estimators.gains.design_observer`)."""

DISTURBANCE_MODELS: tuple[Choice, ...] = (
    Choice("constant", "the paper's: τw(k+1) = τw(k) (3 observer states)"),
    Choice(
        "ramp",
        "a persistent rate: τw(k+1) = τw + Ts·ṙ, ṙ(k+1) = β ṙ (4 observer states; observer.rate_tau_s)",
        (Param("rate_tau_s", 2.0, "s", 1e-3, 1e6, "rate persistence", per_T=4.0),),
    ),
    Choice(
        "gust",
        "a mean wind plus a decaying gust: τw = τ̄ + τg, τg(k+1) = φ τg (4 states; observer.gust_tau_s)",
        (Param("gust_tau_s", 1.0, "s", 1e-3, 1e6, "gust decay", per_T=2.0),),
    ),
)
"""Wind-torque models of the observer and the prediction (``[observer] disturbance``): the one list of structures,
each the folder ``cwstab/estimators/<name>/`` whose spec :data:`cwstab.estimators.registry.STRUCTURES` takes (a
test checks the spec's name and description equal the entry's). A new structure is its folder and one line here;
its ``params`` are its own ``[observer]`` settings (:func:`structure_params`)."""


def structure_params() -> tuple[Param, ...]:
    """Every wind-torque structure's own ``[observer]`` settings, in registry order (each name once)."""
    out: dict[str, Param] = {}
    for c in DISTURBANCE_MODELS:
        for p in c.params:
            out.setdefault(p.name, p)
    return tuple(out.values())


QP_BACKENDS: tuple[Choice, ...] = (
    Choice("cvxpy", "the reference: a parametrised DPP problem through cvxpy"),
    Choice("daqp", "the fast direct path: DAQP on the condensed scaled QP"),
)
"""Constrained-MPC QP paths (``[mpc] qp_backend``; :func:`cwstab.controllers.registry.make_qp_solver`)."""

CVXPY_SOLVERS: tuple[Choice, ...] = (
    Choice("CLARABEL", "interior point (default)"),
    Choice("OSQP", "ADMM"),
)
"""Solvers the cvxpy QP path may use (``[mpc] cvxpy_solver``)."""

PLANTS: tuple[Choice, ...] = (
    Choice("simple", "the roll model with delay and saturation"),
    Choice("motors", "the paper's two wingtip motors, eq. 2–5"),
)
"""Simulated plants (``[sim] plant``, ``--plant``; :func:`cwstab.simulate.closed_loop.make_plant`)."""

SCENARIO_KINDS: tuple[Choice, ...] = (
    Choice("weight_steps", "weights hung at the wingtip at given times"),
    Choice("torque_steps", "wind-torque steps"),
    Choice("wind_speed", "a crosswind speed profile through the wind-torque model"),
    Choice("cosine_gust", "a 1 − cos gust"),
    Choice("turbulence", "a mean crosswind with Dryden turbulence (MIL-F-8785C), seeded"),
)
"""Disturbance kinds of a ``[scenarios.NAME]`` table (:mod:`cwstab.simulate.scenarios`)."""

EXPORT_TARGETS: tuple[Choice, ...] = (Choice("cortex-m4", "Cortex-M4F, hard float, -Os (arm-none-eabi-gcc)"),)
"""Cross-compilation targets of ``cwstab design --target`` (:func:`cwstab.export.firmware.build_firmware`)."""
