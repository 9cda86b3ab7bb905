"""cwstab: estimation-based MPC for crosswind roll stabilisation of a large buoyant wing.

The package follows the data flow ``log -> identify -> model -> design -> controllers ->
simulate -> metrics -> report/export``; nothing is computed or read at import time.

From Python (the front door, :mod:`cwstab.api`, imported on first use so that ``import cwstab`` and
``cwstab --help`` stay light)::

    import cwstab
    ident = cwstab.identify(["data/weight_test.csv", "data/motor_steps.csv"])
    d = cwstab.design(ident)                       # d.review, d.closed_loop() (a control.StateSpace)
    result = cwstab.compare(d, ["step_15lb"])
    fig = cwstab.compare_figure(result)

``identify``, ``design``, ``simulate`` and ``compare`` are also subpackages of cwstab: when one of them
is imported, its module is made callable (its class becomes :class:`_Verb`) and a call runs the
function of the same name in :mod:`cwstab.api`; ``cwstab.design.bundle`` and every other submodule stay
as they are. The other names of :data:`__all__` are looked up in :mod:`cwstab.api` by ``__getattr__``.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType
from typing import Any

__version__ = "0.2.0"

_VERBS = ("identify", "design", "simulate", "compare")
"""Names that are both a subpackage and a function of :mod:`cwstab.api`."""
_API: tuple[str, ...] = ("CompareResult", "Design", "IdentSettings", "IdentifiedModel", "RollModel", "Settings")
_API += ("SimResult", "compare_figure", "controller_name", "load_design", "metrics_table")
_FRONT = "cwstab.api"  # imported by name only, when first used (the floor plan's root stays on floor 0)

__all__ = ["__version__", *_VERBS, *_API]


class _Verb(ModuleType):
    """A subpackage that is also the front door's function of the same name (``cwstab.design(model)``)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        fn = getattr(importlib.import_module(_FRONT), self.__name__.rpartition(".")[2])
        return fn(*args, **kwargs)


class _Package(ModuleType):
    """The cwstab package: makes the verb subpackages callable as the import system binds them here."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _VERBS and type(value) is ModuleType:
            value.__class__ = _Verb
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    if name in _VERBS:  # not imported yet: importing binds (and wraps) it
        return importlib.import_module(f"{__name__}.{name}")
    if name in _API:
        return getattr(importlib.import_module(_FRONT), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


sys.modules[__name__].__class__ = _Package
