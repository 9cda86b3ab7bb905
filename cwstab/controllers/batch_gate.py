"""The sensor gate for N rows (the batched engine's) and its counters.

:class:`BatchGate` (defined in :mod:`cwstab.safety`, re-exported here) is :class:`cwstab.safety.GateLaw` — the
one implementation of the gate — on numpy arrays of N rows (:class:`cwstab.safety.ArrayOps`); the single
run's :class:`cwstab.safety.SensorGate` is the same class on plain floats.
:mod:`cwstab.simulate.batch` runs the batched laws.
"""

from __future__ import annotations

from cwstab.safety import BatchGate
from cwstab.validate import IntArray

__all__ = ["BatchGate", "GateCounters"]


class GateCounters:
    """The counters of a batched controller's sensor gate, per row."""

    gate: BatchGate

    @property
    def rejected(self) -> IntArray:
        """Readings rejected per row since reset."""
        return self.gate.rejected

    @property
    def failures(self) -> IntArray:
        """Declared sensor failures per row since reset."""
        return self.gate.failures
