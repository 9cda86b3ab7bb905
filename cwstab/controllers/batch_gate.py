"""The sensor gate for N rows (the batched engine's) and its counters.

:class:`BatchGate` is :class:`cwstab.safety.GateLaw` — the one implementation of the gate — on numpy arrays
of N rows (:class:`cwstab.safety.ArrayOps`); the single run's :class:`cwstab.safety.SensorGate` is the same
class on plain floats. :mod:`cwstab.simulate.batch` runs the batched laws.
"""

from __future__ import annotations

from cwstab.safety import ArrayOps, GateLaw, GateParams
from cwstab.validate import BoolArray, FloatArray, IntArray


class BatchGate(GateLaw[FloatArray, BoolArray, IntArray]):
    """:class:`cwstab.safety.GateLaw` for N rows: the same rules, the same lines (docs/safety.md).

    Parameters
    ----------
    params : GateParams
        The gate's numbers (one gate design for every row).
    n : int
        Rows.
    """

    def __init__(self, params: GateParams, n: int) -> None:
        self.params = params
        self.n = n
        self.ops = ArrayOps(n)
        self.reset()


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
