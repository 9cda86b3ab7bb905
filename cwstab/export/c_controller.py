"""The exported C controller's sources: copy the static C files and write their build fragment.

The controller sources are static files (``templates/cwstab_controller.{h,c}``); every number comes
from ``cwstab_gains.h`` (:mod:`cwstab.export.c_header`). Compiling them (host and tests), DAQP's
C sources and the ctypes loader are in :mod:`cwstab.export.c_build`; the cross build in
:mod:`cwstab.export.firmware` and :mod:`cwstab.verify.pil`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from cwstab.design.bundle import EstimationMPCDesign
from cwstab.export.c_build import DAQP_CORE, DAQP_VERSION, NO_HEAP_WRAP, SOURCES
from cwstab.export.c_header import estimator_c
from cwstab.fileio import atomic_write_text

BUILD_MK = "cwstab_build.mk"
"""Make fragment with the compile flags of the exported files (precision-specific)."""


def _build_mk(double: bool) -> str:
    prec = "double (cwstab_gains.h generated with --double)" if double else "float (cwstab_gains.h default)"
    daqp_def = "" if double else " -DDAQP_SINGLE_PRECISION"
    return (
        f"# {BUILD_MK}: how to compile the exported controller; precision: {prec}.\n"
        "# Unconstrained MPC: compile $(CWSTAB_SRCS) alone (no extra flags, no DAQP, no libm).\n"
        f"# Constrained MPC: set DAQP_DIR to csrc/ of the daqp=={DAQP_VERSION} sdist on PyPI, compile\n"
        "# $(CWSTAB_SRCS), $(CWSTAB_QP_SRCS) and $(DAQP_SRCS) with $(CWSTAB_CPPFLAGS) (DAQP and cwstab\n"
        "# must agree on the precision) and link with $(CWSTAB_LDLIBS). Only DAQP's core is needed\n"
        "# (cwstab_daqp_lean.c replaces its optional modules); no heap: on a bare-metal target add\n"
        "# -DCWSTAB_NO_HEAP to $(CWSTAB_QP_SRCS) and $(CWSTAB_NO_HEAP_LDFLAGS) to the link.\n"
        "CWSTAB_SRCS = cwstab_controller.c\n"
        "CWSTAB_QP_SRCS = cwstab_daqp_lean.c\n"
        f"CWSTAB_CPPFLAGS = -DCWSTAB_CONSTRAINED=1{daqp_def} -I$(DAQP_DIR)/include\n"
        f"DAQP_SRCS = {' '.join('$(DAQP_DIR)/src/' + c for c in DAQP_CORE)}\n"
        f"CWSTAB_NO_HEAP_LDFLAGS = {' '.join(NO_HEAP_WRAP)}\n"
        "CWSTAB_LDLIBS = -lm\n"
    )


def write_controller_sources(out_dir: Path, *, double: bool, design: EstimationMPCDesign | None = None) -> list[Path]:
    """Copy the controller's C files and :data:`BUILD_MK` into ``out_dir``; byte-for-byte deterministic.

    Parameters
    ----------
    out_dir : Path
        Existing directory (next to ``cwstab_gains.h``).
    double : bool
        Precision of the gains header; only the flags in :data:`BUILD_MK` depend on it.
    design : EstimationMPCDesign, optional
        The design exported: an estimator family with its own C (:func:`cwstab.export.c_header.estimator_c`)
        adds its files (``cwstab_controller.c`` includes them; nothing more to compile).

    Returns
    -------
    list of Path
        The files written, in a fixed order.
    """
    out_dir = Path(out_dir)
    written = []
    pkg = resources.files("cwstab.export") / "templates"
    for name in SOURCES:
        text = (pkg / name).read_text(encoding="utf-8")
        atomic_write_text(out_dir / name, text)
        written.append(out_dir / name)
    part = None if design is None else estimator_c(design)
    if part is not None:
        fam = resources.files(part.package)
        for name in part.files:
            atomic_write_text(out_dir / name, (fam / name).read_text(encoding="utf-8"))
            written.append(out_dir / name)
    atomic_write_text(out_dir / BUILD_MK, _build_mk(double))
    written.append(out_dir / BUILD_MK)
    return written
