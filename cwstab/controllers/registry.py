"""The controllers cwstab builds, compares and reports: the specs of the one list of families.

:data:`CONTROLLERS` holds the specs the family folders declare (``controllers/<family>/__init__.py``, a
:class:`~cwstab.controllers.spec.ControllerSpec` each, ``SPEC`` or ``SPECS``), one folder after the other in
the order of :data:`cwstab.controllers.names.FAMILIES`, the one list. ``cwstab compare --controller``
choices, the default set of a comparison, the batched engine, the stability review, the C export's variants,
the report's order, line styles, labels and paper roles all derive from it; nothing outside the family folders
matches a controller's name. A new family is its folder and one line in ``FAMILIES`` (docs/architecture.md).
Names met in files that are not registered (an older or newer comparison) are kept by the readers and shown
after the registered ones with a default style.
"""

from __future__ import annotations

from importlib import import_module

from cwstab.controllers.context import BuildContext
from cwstab.controllers.mpc import QP_SOLVERS, make_qp_solver
from cwstab.controllers.names import FAMILIES
from cwstab.controllers.spec import BatchController, ControllerSpec, LinearPart, linear_of
from cwstab.errors import ConfigError, DesignError
from cwstab.realisation import Realisation

__all__ = [
    "BATCH_NAMES",
    "CONTROLLERS",
    "CONTROLLER_NAMES",
    "QP_SOLVERS",
    "BatchController",
    "ControllerSpec",
    "LinearPart",
    "batch_controller",
    "c_variant_name",
    "c_variants",
    "controller_order",
    "controller_spec",
    "family_specs",
    "linear_of",
    "linear_realisation",
    "make_qp_solver",
    "role_name",
]


def family_specs(folder: str) -> tuple[ControllerSpec, ...]:
    """The specs family ``folder`` (``cwstab/controllers/<folder>/``) declares: its ``SPECS``, or ``(SPEC,)``."""
    mod = import_module(f"cwstab.controllers.{folder}")
    specs = getattr(mod, "SPECS", None)
    return tuple(specs) if specs is not None else (mod.SPEC,)


CONTROLLERS: tuple[ControllerSpec, ...] = tuple(s for folder in FAMILIES for s in family_specs(folder))
"""Every controller, in report order (the paper: PID dashed blue, constrained MPC solid magenta)."""

CONTROLLER_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS)
"""The registered names, in report order."""

BATCH_NAMES: tuple[str, ...] = tuple(c.name for c in CONTROLLERS if c.batch is not None)
"""The controllers the batched engine runs (those whose family has a batched law)."""


def controller_spec(name: str) -> ControllerSpec | None:
    """The registered controller ``name``, or None."""
    return next((c for c in CONTROLLERS if c.name == name), None)


def linear_realisation(name: str, ctx: BuildContext) -> Realisation:
    """The linear part of registered controller ``name`` built from ``ctx`` (asked of its family's spec)."""
    spec = controller_spec(name)
    if spec is None or spec.realise is None:
        raise DesignError(f"controller {name!r}: no linear realisation is registered")
    return spec.realise(ctx)


def batch_controller(name: str, ctx: BuildContext, n: int) -> BatchController:
    """The batched law of registered controller ``name`` for ``n`` rows (a ConfigError if it has none)."""
    spec = controller_spec(name)
    if spec is None or spec.batch is None:
        raise ConfigError(f"controller {name!r}: unknown (expected one of {', '.join(BATCH_NAMES)})")
    return spec.batch(ctx, n)


def role_name(role: str) -> str:
    """The name of the controller playing ``role`` in the paper (:attr:`ControllerSpec.paper_role`)."""
    return next(c.name for c in CONTROLLERS if c.paper_role == role)


def c_variants() -> dict[str, bool]:
    """The C export's variants: controller name → whether it is the constrained (QP) build."""
    return {c.name: c.qp for c in CONTROLLERS if c.c_export}


def c_variant_name(constrained: bool) -> str:
    """The name of the exported controller whose C variant is the constrained (True) or the explicit build."""
    return next(n for n, qp in c_variants().items() if qp == constrained)


def controller_order(found: list[str] | tuple[str, ...]) -> list[str]:
    """``found`` in registry order, names not registered kept after them in their order of appearance."""
    uniq = list(dict.fromkeys(found))
    return [n for n in CONTROLLER_NAMES if n in uniq] + [n for n in uniq if n not in CONTROLLER_NAMES]
