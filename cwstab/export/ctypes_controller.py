"""The compiled C controller as a cwstab :class:`~cwstab.controllers.base.Controller`.

:class:`CompiledController` wraps a library built by :func:`cwstab.export.c_build.compile_shared`
(loaded through ctypes by :class:`cwstab.export.c_build.CController`) so that ``simulate``,
``compare`` and the report can run the exported C exactly where they run a Python controller —
``cwstab compare --design DIR --c`` is built on it. Every step is one call of ``cwstab_step``;
the counters are the C state's.
"""

from __future__ import annotations

from pathlib import Path

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ExportError
from cwstab.export.c_build import CController


class CompiledController:
    """The exported controller (unconstrained or constrained, float or double) behind the Controller protocol.

    Parameters
    ----------
    lib_path : Path
        A shared library from :func:`cwstab.export.c_build.compile_shared`.
    design : EstimationMPCDesign
        The design the library was exported from (gives ``Ts``; checked against the library's
        variant and sample time).
    name : str, optional
        Identifier; default ``c_mpc_constrained`` / ``c_mpc_unconstrained``.

    Raises
    ------
    ExportError
        The library cannot be loaded, its set-up fails, or its sample time is not the design's.
    """

    def __init__(self, lib_path: Path, design: EstimationMPCDesign, name: str | None = None) -> None:
        try:
            self._c = CController(Path(lib_path))
        except OSError as exc:
            raise ExportError(f"{lib_path}: cannot load the compiled controller ({exc})") from None
        self.design = design
        self.Ts: float = design.Ts
        lib_ts = self._c.sample_time_s
        if abs(lib_ts - design.Ts) > 1e-6 * design.Ts:
            raise ExportError(f"{lib_path}: compiled for Ts = {lib_ts:.9g} s, the design has {design.Ts:.9g} s")
        self.constrained = self._c.constrained
        self.double = self._c.real_size == 8
        self.name: str = name or ("c_mpc_constrained" if self.constrained else "c_mpc_unconstrained")

    def reset(self) -> None:
        """Re-initialise the C state (zero estimate, empty buffer, zero counters)."""
        self._c.reset()

    def step(self, y: float) -> float:
        """Measured θ (rad) → torque command (N·m), computed by ``cwstab_step``."""
        return self._c.step(y)

    def step_bits(self, bits: int) -> float:
        """One step on a reading given as its IEEE bit pattern (uint32 for float, uint64 for double)."""
        return self._c.step_bits(bits)

    @property
    def tau_w_hat(self) -> float:
        """The filtered wind estimate fed forward at the last step, N·m."""
        return self._c.tau_w_hat

    @property
    def qp_fallbacks(self) -> int:
        """Steps on which the QP failed (or reached its iteration cap) since reset."""
        return self._c.qp_fallbacks

    @property
    def qp_iter_cap_hits(self) -> int:
        """QP solves stopped at the exported iteration cap since reset."""
        return self._c.qp_iter_cap_hits

    @property
    def rejected_samples(self) -> int:
        """Readings the C sensor gate rejected since reset."""
        return self._c.rejected_samples

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since reset."""
        return self._c.sensor_failures

    def close(self) -> None:
        """Release the state (a no-op for the C: it has no heap)."""
        self._c.close()
