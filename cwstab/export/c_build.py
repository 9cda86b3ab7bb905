"""A small C build helper for the exported controller: DAQP's sources, compiler flags, host builds, ctypes.

Used by the tests, ``make firmware``/``make pil`` (through :mod:`cwstab.export.firmware`) and the
benchmarks. The constrained variant (``-DCWSTAB_CONSTRAINED=1``) solves the condensed QP with
DAQP, whose C sources are a dependency taken from the pinned ``daqp`` source distribution on PyPI,
never committed (:func:`fetch_daqp_sources`; ``make daqp`` runs it as ``cwstab fetch-daqp build/daqp-src``).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import struct
import subprocess
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

from cwstab.errors import ExportError
from cwstab.export.daqp_sources import (  # re-exported: the DAQP sources moved there
    DAQP_CORE,
    DAQP_ENV,
    DAQP_SDIST_SHA256,
    DAQP_SDIST_URL,
    DAQP_VERSION,
    daqp_core_sources,
    fetch_daqp_sources,
    find_daqp_sources,
    require_daqp_sources,
)

__all__ = [
    "DAQP_CORE",
    "DAQP_ENV",
    "DAQP_SDIST_SHA256",
    "DAQP_SDIST_URL",
    "DAQP_VERSION",
    "NO_HEAP_WRAP",
    "SOURCES",
    "CController",
    "build_objects",
    "compile_harness",
    "compile_shared",
    "daqp_core_sources",
    "daqp_float_flags",
    "fetch_daqp_sources",
    "find_daqp_sources",
    "require_daqp_sources",
]

SOURCES = ("cwstab_controller.h", "cwstab_controller.c", "cwstab_daqp_lean.c", "cwstab_daqp_float.h")
"""The controller's static C files (templates/): the controller, the stubs replacing DAQP's optional
modules, and the header force-included into DAQP's sources in a float build."""
NO_HEAP_WRAP = ("-Wl,--wrap=malloc", "-Wl,--wrap=calloc", "-Wl,--wrap=realloc", "-Wl,--wrap=free")
"""Target link flags binding the allocator references left in unreachable DAQP code to heap-less stubs."""


def daqp_float_flags(out_dir: Path) -> list[str]:
    """Extra flags of DAQP's sources in a float build: float constants and ``sqrtf`` (cwstab_daqp_float.h)."""
    return ["-fsingle-precision-constant", "-fno-math-errno", "-include", str(Path(out_dir) / SOURCES[3])]


STRICT_FLAGS = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-Wdouble-promotion",
    "-Wfloat-conversion",
)
"""Warnings the controller (not DAQP, which is third-party) is compiled with."""
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
"""Flags of the sanitizer build (ASan + UBSan; any finding aborts)."""


# --- compiling ----------------------------------------------------------------------------------


def _run(cmd: list[str], what: str) -> None:
    if shutil.which(cmd[0]) is None:
        raise ExportError(f"{what}: compiler {cmd[0]!r} not found")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        msg = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[:6])
        raise ExportError(f"{what}: {' '.join(cmd[:1])} failed: {msg}")


def _daqp_objects(csrc: Path, obj_dir: Path, cc: str, flags: list[str]) -> list[Path]:
    """Compile DAQP's sources (own flags, no -Werror: third-party) in parallel; reuse up-to-date objects."""
    if shutil.which(cc) is None:
        raise ExportError(f"compiler {cc!r} not found")
    obj_dir.mkdir(parents=True, exist_ok=True)
    srcs = daqp_core_sources(csrc)
    objs = [obj_dir / (s.stem + ".o") for s in srcs]
    pending = []
    for s, o in zip(srcs, objs, strict=True):
        if not o.is_file() or o.stat().st_mtime < s.stat().st_mtime:
            cmd = [cc, *flags, "-I", str(csrc / "include"), "-c", str(s), "-o", str(o)]
            pending.append((cmd, s))
    width = max(1, min(4, os.cpu_count() or 1))
    while pending:
        batch, pending = pending[:width], pending[width:]
        procs = [(subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), s) for c, s in batch]
        errors = []
        for p, s in procs:  # wait for the whole batch before reporting
            _out, err = p.communicate()
            if p.returncode != 0:
                errors.append(f"compiling DAQP {s.name} failed: {' | '.join(err.strip().splitlines()[:4])}")
        if errors:
            raise ExportError(errors[0])
    return objs


def _variant_flags(out_dir: Path, csrc: Path | None, *, double: bool, constrained: bool) -> list[str]:
    flags = ["-I", str(out_dir)]
    if constrained:
        if csrc is None:
            raise ExportError("the constrained controller needs the DAQP C sources")
        flags += ["-DCWSTAB_CONSTRAINED=1", "-I", str(csrc / "include")]
        if not double:
            flags.append("-DDAQP_SINGLE_PRECISION")
    return flags


def build_objects(
    out_dir: Path,
    daqp_src: Path | None,
    *,
    double: bool,
    constrained: bool = True,
    sanitize: bool = False,
    pic: bool = True,
    daqp_cache: Path | None = None,
) -> list[Path]:
    """Compile ``out_dir``'s controller (strict flags) and, if constrained, DAQP; return the objects.

    DAQP's objects go to ``daqp_cache`` (default ``out_dir/obj``) in a directory named after their
    flags, so several exports can share one DAQP build.
    """
    out_dir = Path(out_dir)
    if not (out_dir / "cwstab_gains.h").is_file() or not (out_dir / SOURCES[1]).is_file():
        raise ExportError(f"{out_dir}: expected cwstab_gains.h and {SOURCES[1]} (run `cwstab design`)")
    csrc = require_daqp_sources(daqp_src) if constrained else None
    tag = f"{'con' if constrained else 'unc'}-{'double' if double else 'float'}{'-san' if sanitize else ''}"
    # sanitizer builds at -O0: best diagnostics, and ASan at -O2 triples DAQP's compile time (~25 s)
    extra = ["-O0" if sanitize else "-O2", *(["-fPIC"] if pic else []), *(SANITIZE_FLAGS if sanitize else ())]
    vflags = _variant_flags(out_dir, csrc, double=double, constrained=constrained)
    key = hashlib.sha256(" ".join([*extra, *vflags]).encode()).hexdigest()[:8]  # new flags, new objects
    obj_dir = out_dir / "obj" / f"{tag}-{key}"
    obj_dir.mkdir(parents=True, exist_ok=True)
    ctrl = obj_dir / "cwstab_controller.o"
    _run(["gcc", *STRICT_FLAGS, *extra, *vflags, "-c", str(out_dir / SOURCES[1]), "-o", str(ctrl)], SOURCES[1])
    objs = [ctrl]
    if csrc is not None:
        lean = obj_dir / "cwstab_daqp_lean.o"
        _run(["gcc", *STRICT_FLAGS, *extra, *vflags, "-c", str(out_dir / SOURCES[2]), "-o", str(lean)], SOURCES[2])
        objs.append(lean)
        # the force-included header is the package's copy (same bytes as out_dir's): one DAQP build per flags
        tmpl = Path(str(resources.files("cwstab.export") / "templates"))
        dflags = ["-std=c99", *extra, *([] if double else ["-DDAQP_SINGLE_PRECISION", *daqp_float_flags(tmpl)])]
        dkey = hashlib.sha256(" ".join([str(csrc), *dflags]).encode()).hexdigest()[:8]
        cache = Path(daqp_cache) if daqp_cache is not None else out_dir / "obj"
        objs += _daqp_objects(csrc, cache / f"daqp-{dkey}", "gcc", dflags)
    return objs


def compile_shared(
    out_dir: Path,
    daqp_src: Path | None,
    *,
    double: bool,
    sanitize: bool = False,
    constrained: bool = True,
    daqp_cache: Path | None = None,
) -> Path:
    """Build ``out_dir/libcwstab_<variant>_<precision>.so`` for ctypes; return its path.

    Parameters
    ----------
    out_dir : Path
        Directory with ``cwstab_gains.h`` and the controller sources.
    daqp_src : Path or None
        DAQP sdist root or its ``csrc``; None looks it up (:func:`find_daqp_sources`).
    double : bool
        Must match the gains header's precision.
    sanitize : bool
        Add ASan/UBSan (such a library only loads with the ASan runtime preloaded).
    constrained : bool
        The DAQP variant (True) or the explicit law only.
    daqp_cache : Path, optional
        Where DAQP's objects are kept (see :func:`build_objects`).
    """
    objs = build_objects(
        out_dir, daqp_src, double=double, constrained=constrained, sanitize=sanitize, daqp_cache=daqp_cache
    )
    name = f"libcwstab_{'con' if constrained else 'unc'}_{'double' if double else 'float'}"
    lib = Path(out_dir) / f"{name}{'_san' if sanitize else ''}.so"
    san = list(SANITIZE_FLAGS) if sanitize else []
    _run(["gcc", "-shared", *san, *map(str, objs), "-o", str(lib), "-lm"], lib.name)
    return lib


def compile_harness(
    out_dir: Path,
    daqp_src: Path | None,
    harness_c: Path,
    *,
    double: bool,
    constrained: bool = True,
    sanitize: bool = False,
    daqp_cache: Path | None = None,
) -> Path:
    """Build an executable from ``harness_c`` (strict flags) linked with the controller; return its path."""
    objs = build_objects(
        out_dir, daqp_src, double=double, constrained=constrained, sanitize=sanitize, pic=False, daqp_cache=daqp_cache
    )
    csrc = find_daqp_sources(daqp_src) if constrained else None
    vflags = _variant_flags(Path(out_dir), csrc, double=double, constrained=constrained)
    san = list(SANITIZE_FLAGS) if sanitize else []
    tag = f"{'con' if constrained else 'unc'}_{'double' if double else 'float'}{'_san' if sanitize else ''}"
    exe = Path(out_dir) / f"harness_{tag}"
    cmd = [
        "gcc",
        *STRICT_FLAGS,
        "-O0" if sanitize else "-O2",
        *san,
        *vflags,
        str(harness_c),
        *map(str, objs),
        "-o",
        str(exe),
        "-lm",
    ]
    _run(cmd, Path(harness_c).name)
    return exe


class CController:
    """The compiled controller loaded through ctypes: ``reset()``, ``step(y) -> τ`` like the Python one.

    Parameters
    ----------
    lib_path : Path
        A library from :func:`compile_shared`.
    """

    def __init__(self, lib_path: Path) -> None:
        self.lib = ctypes.CDLL(str(lib_path))
        size = ctypes.c_int(0)
        self.constrained = bool(self.lib.cwstab_variant(ctypes.byref(size)))
        self.real = ctypes.c_double if size.value == 8 else ctypes.c_float
        self.real_size = int(size.value)
        self.lib.cwstab_sample_time_s.restype = ctypes.c_double
        self.sample_time_s = float(self.lib.cwstab_sample_time_s())
        self.lib.cwstab_state_size.restype = ctypes.c_ulong
        self.lib.cwstab_step.restype = self.real
        self.lib.cwstab_step.argtypes = [ctypes.c_void_p, self.real]
        self.lib.cwstab_tau_w_hat.restype = self.real
        self.lib.cwstab_tau_w_hat.argtypes = [ctypes.c_void_p]
        for counter in ("cwstab_qp_fallbacks", "cwstab_rejected", "cwstab_failures", "cwstab_qp_iter_cap_hits"):
            getattr(self.lib, counter).restype = ctypes.c_ulong
            getattr(self.lib, counter).argtypes = [ctypes.c_void_p]
        self.lib.cwstab_init.argtypes = [ctypes.c_void_p]
        self.lib.cwstab_free.argtypes = [ctypes.c_void_p]
        # an estimator family with its own fast step (the IMU estimator: cwstab_imu_sample)
        self.imu = hasattr(self.lib, "cwstab_imu_sample")
        if self.imu:
            self.lib.cwstab_imu_sample.restype = ctypes.c_int
            self.lib.cwstab_imu_sample.argtypes = [ctypes.c_void_p, ctypes.POINTER(self.real), ctypes.c_int]
            self.lib.cwstab_imu_overruns.restype = ctypes.c_ulong
            self.lib.cwstab_imu_overruns.argtypes = [ctypes.c_void_p]
            self.lib.cwstab_imu_state.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)]
        # two IMUs: the cross-IMU check (cwstab_imu_isolation)
        self.imu_iso = hasattr(self.lib, "cwstab_imu_isolation")
        if self.imu_iso:
            self.lib.cwstab_imu_isolation.restype = ctypes.c_int
            self.lib.cwstab_imu_isolation.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_ulong)]
        self._state = ctypes.create_string_buffer(int(self.lib.cwstab_state_size()))
        self._live = False
        self.reset()

    def reset(self) -> None:
        """Free and re-initialise the state (zero estimate, empty buffer, zero counters)."""
        if self._live:
            self.lib.cwstab_free(self._state)
        flag = int(self.lib.cwstab_init(self._state))
        if flag != 0:
            raise ExportError(f"cwstab_init failed (DAQP set-up flag {flag})")
        self._live = True

    def step(self, y: float) -> float:
        """Measured θ (rad) → saturated torque command (N·m)."""
        return float(self.lib.cwstab_step(self._state, y))

    def step_bits(self, bits: int) -> float:
        """One step on a reading given as its IEEE bit pattern (uint32 for float, uint64 for double)."""
        fmt = "<Q" if self.real is ctypes.c_double else "<I"
        y = self.real.from_buffer_copy(struct.pack(fmt, bits))
        return float(self.lib.cwstab_step(self._state, y))

    def imu_sample(self, readings: Sequence[float]) -> int:
        """One IMU sample (``cwstab_imu_sample``): the channels' readings, rad / rad/s; the accepted-channel mask.

        An ExportError when the library has no IMU estimator.
        """
        if not self.imu:
            raise ExportError("cwstab_imu_sample: the library was not exported with observer.sensors = 'all'")
        arr = (self.real * max(1, len(readings)))(*readings)
        return int(self.lib.cwstab_imu_sample(self._state, arr, len(readings)))

    def imu_state(self, n: int) -> list[float]:
        """The IMU estimator's state ``x̂`` (``n`` = CWSTAB_IMU_NX values; xh + xl in a float build)."""
        out = (ctypes.c_double * n)()
        self.lib.cwstab_imu_state(self._state, out)
        return list(out)

    def imu_isolation(self) -> tuple[int, int, int]:
        """``(isolated slots (bit s), isolations, recoveries)`` of the two-IMU cross check (``cwstab_imu_isolation``).

        An ExportError when the library has no cross check (one IMU, or no IMU estimator).
        """
        if not self.imu_iso:
            raise ExportError("cwstab_imu_isolation: the library has no two-IMU cross check")
        counts = (ctypes.c_ulong * 2)()
        slots = int(self.lib.cwstab_imu_isolation(self._state, counts))
        return slots, int(counts[0]), int(counts[1])

    @property
    def imu_overruns(self) -> int:
        """IMU samples the C ignored (more than one period's) since the last reset."""
        return int(self.lib.cwstab_imu_overruns(self._state)) if self.imu else 0

    @property
    def rejected_samples(self) -> int:
        """Readings the sensor gate rejected since the last reset."""
        return int(self.lib.cwstab_rejected(self._state))

    @property
    def sensor_failures(self) -> int:
        """Declared sensor failures since the last reset."""
        return int(self.lib.cwstab_failures(self._state))

    @property
    def qp_iter_cap_hits(self) -> int:
        """QP solves stopped at the iteration cap since the last reset."""
        return int(self.lib.cwstab_qp_iter_cap_hits(self._state))

    @property
    def tau_w_hat(self) -> float:
        """Filtered wind estimate fed forward at the last step, N·m."""
        return float(self.lib.cwstab_tau_w_hat(self._state))

    @property
    def qp_fallbacks(self) -> int:
        """QP failures since the last reset."""
        return int(self.lib.cwstab_qp_fallbacks(self._state))

    def close(self) -> None:
        """Release DAQP's workspace."""
        if self._live:
            self.lib.cwstab_free(self._state)
            self._live = False
