"""The one error hierarchy of cwstab.

Every error the library raises on purpose derives from :class:`CwstabError`; the CLI turns
each of them into a one-line message and a non-zero exit code. The subclasses also derive
from :class:`ValueError` so that library users who catch ``ValueError`` keep working.
"""

from __future__ import annotations


class CwstabError(Exception):
    """Base class of every error cwstab raises on purpose."""


class ConfigError(CwstabError, ValueError):
    """A setting or a configuration file is invalid (unknown key, wrong type, bad value)."""


class LogError(CwstabError, ValueError):
    """A test log cannot be used: unreadable, missing columns, bad rows, bad sampling."""


class ModelError(CwstabError, ValueError):
    """A physical model is invalid or lacks what the caller needs (e.g. no delay)."""


class DesignError(CwstabError, ValueError):
    """An observer or controller design cannot be made or is unstable."""


class SolverError(CwstabError, RuntimeError):
    """A numerical solver failed in a way that has no fallback."""


class SimulationError(CwstabError, ArithmeticError):
    """A closed-loop simulation diverged (a non-finite trajectory): an error, not a metric."""


class IdentificationError(CwstabError, ValueError):
    """Identification cannot give an answer from the logs (no excitation, no convergence)."""


class ExportError(CwstabError, OSError):
    """Exported files cannot be written or compiled."""


class ReportError(CwstabError, ValueError):
    """The outputs a report is assembled from are missing or malformed (metrics, trajectories, design)."""
