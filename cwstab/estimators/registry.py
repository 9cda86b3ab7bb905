"""The wind-torque structures the observer and the prediction run on: the one list of structures.

:data:`STRUCTURES` lists the specs the structure folders declare (``estimators/<structure>/__init__.py``, a
:class:`~cwstab.estimators.spec.DisturbanceStructure` each). The estimator design, the MPC's rate term, the
design review, design.json and the tuner ask a spec; nothing outside the folders matches a structure's name.
:data:`cwstab.registry.DISTURBANCE_MODELS` (floor 0, what the config validates against) is their names and
descriptions written out; a test checks they are equal. A new structure is its folder, one line here and
its line there (docs/architecture.md).
"""

from __future__ import annotations

from cwstab.errors import DesignError
from cwstab.estimators import constant, ramp
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.model import AugmentedModel

__all__ = ["STRUCTURES", "STRUCTURE_NAMES", "DisturbanceStructure", "rate_structure", "structure", "structure_of"]

STRUCTURES: tuple[DisturbanceStructure, ...] = (constant.SPEC, ramp.SPEC)
"""Every wind-torque structure; the first is the default (and that of a design.json that predates the choice)."""

STRUCTURE_NAMES: tuple[str, ...] = tuple(s.name for s in STRUCTURES)
"""The registered names, in declaration order."""


def structure(name: str) -> DisturbanceStructure:
    """The registered structure ``name`` (a DesignError if there is none)."""
    found = next((s for s in STRUCTURES if s.name == name), None)
    if found is None:
        raise DesignError(f"observer.disturbance: {name!r}: expected one of {', '.join(STRUCTURE_NAMES)}")
    return found


def structure_of(aug: AugmentedModel) -> DisturbanceStructure:
    """The structure an augmented model was built with (asked by its number of observer states)."""
    found = next((s for s in STRUCTURES if s.n_states == aug.n), None)
    if found is None:
        raise DesignError(f"augmented: {aug.n} observer states match no registered wind-torque structure")
    return found


def rate_structure() -> DisturbanceStructure:
    """The structure that carries a persistent torque rate (``rate_tau_s``; the tuner's rate parameters)."""
    return next(s for s in STRUCTURES if s.has_rate)
