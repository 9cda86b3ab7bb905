"""The wind-torque structures the observer and the prediction run on: the one list of structures.

:data:`STRUCTURES` holds the specs the structure folders declare (``estimators/<structure>/__init__.py``, a
:class:`~cwstab.estimators.spec.DisturbanceStructure` each), one folder per entry of
:data:`cwstab.registry.DISTURBANCE_MODELS` — the one list (floor 0: the config validates against it and the help
texts quote it without importing the estimators), in its order; a test checks each spec's name and description
equal its entry's. The estimator design, the MPC's rate term, the design review, design.json and the tuner ask
a spec; nothing outside the folders matches a structure's name. A new structure is its folder and one
``Choice`` line in ``DISTURBANCE_MODELS`` (docs/architecture.md).
"""

from __future__ import annotations

from importlib import import_module

from cwstab.errors import DesignError
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.model import AugmentedModel
from cwstab.registry import DISTURBANCE_MODELS

__all__ = [
    "STRUCTURES",
    "STRUCTURE_NAMES",
    "DisturbanceStructure",
    "folder_spec",
    "rate_structure",
    "structure",
    "structure_of",
]


def folder_spec(folder: str) -> DisturbanceStructure:
    """The spec structure ``folder`` (``cwstab/estimators/<folder>/``) declares (its ``SPEC``)."""
    spec: DisturbanceStructure = import_module(f"cwstab.estimators.{folder}").SPEC
    return spec


STRUCTURES: tuple[DisturbanceStructure, ...] = tuple(folder_spec(c.name) for c in DISTURBANCE_MODELS)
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
    """The structure an augmented model was built with (by its number of observer states; among structures of
    the same size, the one whose ``recognise`` accepts its wind block ``A_a[2:, 2:]``)."""
    same = [s for s in STRUCTURES if s.n_states == aug.n]
    if len(same) > 1:
        same = [s for s in same if s.recognise is not None and s.recognise(aug.A[2:, 2:])]
    if len(same) != 1:
        raise DesignError(
            f"augmented: {aug.n} observer states and wind block {aug.A[2:, 2:].tolist()} match "
            f"{'no' if not same else 'more than one'} registered wind-torque structure"
        )
    return same[0]


def rate_structure() -> DisturbanceStructure:
    """The structure that reads ``[observer] rate_tau_s`` (the tuner's rate parameters)."""
    return next(s for s in STRUCTURES if "rate_tau_s" in s.params)
