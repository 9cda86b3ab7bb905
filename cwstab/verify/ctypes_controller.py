"""The compiled C controller as a cwstab :class:`~cwstab.controllers.base.Controller`.

:class:`CompiledController` wraps a library built by :func:`cwstab.export.c_build.compile_shared`
(loaded through ctypes by :class:`cwstab.export.c_build.CController`) so that ``simulate``,
``compare`` and the report can run the exported C exactly where they run a Python controller —
``cwstab compare --design DIR --c`` is built on it. Every step is one call of ``cwstab_step``;
the counters are the C state's.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from cwstab.controllers.registry import c_variants
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ExportError
from cwstab.export.c_build import CController
from cwstab.verify.isolation_view import CEstimatorView, CIsolationView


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
        sensing = design.sensing
        if self._c.imu != (sensing is not None):
            raise ExportError(
                f"{lib_path}: {'an' if self._c.imu else 'no'} IMU estimator in the library, "
                f"{'one' if sensing is not None else 'none'} in the design"
            )
        self.channels: tuple[str, ...] = () if sensing is None else sensing.channel_names
        """The IMU channels :meth:`sense` feeds to ``cwstab_imu_sample`` (empty: the angle of :meth:`step`)."""
        iso = None if sensing is None else sensing.isolation
        if self._c.imu_iso != (iso is not None):
            raise ExportError(f"{lib_path}: the library's two-IMU cross check does not match the design's")
        self.estimator = None if iso is None else CEstimatorView(CIsolationView(self._c.imu_isolation, iso.imus))
        """With two IMUs: ``estimator.isolation`` (``mask``, ``isolations``, ``recoveries``), what
        :func:`cwstab.simulate.closed_loop.simulate` records, read from the C (as Python's
        :class:`cwstab.estimators.imu.observer.IsolationView`)."""
        self._started = False

    def reset(self) -> None:
        """Re-initialise the C state (zero estimate, empty buffer, zero counters)."""
        self._c.reset()
        self._started = False

    def sense(self, block: object) -> None:
        """The IMU samples of the last control period, ``(ratio, channels)`` (rad, rad/s), the last at t_k.

        Each row is one ``cwstab_imu_sample`` call; before the first control step only the last row (the
        sample at t_0: the C's first sample, as :class:`cwstab.estimators.imu.batch.BatchImuObserver` reads
        it). A malformed block is a lost period (the C predicts over it). Without channels: ignored.
        """
        if not self.channels:
            return
        b = np.asarray(block, dtype=float)
        if b.ndim != 2 or b.shape[1] != len(self.channels):
            return
        for row in b[-1:] if not self._started else b:
            self._c.imu_sample(row.tolist())

    def step(self, y: float) -> float:
        """Measured θ (rad) → torque command (N·m), computed by ``cwstab_step``."""
        self._started = True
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


HASH_DEFINE = re.compile(r'^#define CWSTAB_DESIGN_HASH "([^"]*)"', re.MULTILINE)
"""The line of ``cwstab_gains.h`` that names the design.json the gains come from."""


def check_exported_c(design_dir: Path, design: EstimationMPCDesign, content_hash: str) -> None:
    """Refuse C files in ``design_dir`` that are not the export of this design.

    ``cwstab_gains.h`` must carry design.json's ``content_hash`` as ``CWSTAB_DESIGN_HASH`` and be, byte
    for byte, the header :func:`cwstab.export.c_header.render_gains_header` writes for ``design`` (a
    header copied from another design, or edited, is refused); every controller source must be the
    one this cwstab exports (its SHA-256 equal to the template's).

    Parameters
    ----------
    design_dir : Path
        The design directory (``cwstab design --out``).
    design : EstimationMPCDesign
        Its design.json, loaded (and checked) by :func:`cwstab.artifacts.design_json.load_design`.
    content_hash : str
        design.json's content hash.

    Raises
    ------
    ExportError
        Naming the file and the mismatch.
    """
    from cwstab.export.c_build import SOURCES
    from cwstab.export.c_header import HEADER_NAME, estimator_c, render_gains_header

    header = Path(design_dir) / HEADER_NAME
    try:
        text = header.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ExportError(f"{header}: cannot read the exported header ({exc})") from None
    found = HASH_DEFINE.search(text)
    if found is None:
        raise ExportError(f"{header}: no CWSTAB_DESIGN_HASH line; not a header written by `cwstab design`")
    if found.group(1) != content_hash:
        raise ExportError(
            f"{header}: CWSTAB_DESIGN_HASH {found.group(1)[:16]}… is not design.json's content_hash "
            f"{content_hash[:16]}… (the header comes from another design); re-run `cwstab design --out {design_dir}`"
        )
    double = "typedef double cwstab_real_t;" in text
    if text != render_gains_header(design, content_hash, double=double):
        raise ExportError(
            f"{header}: differs from the header of design.json's gains (edited after export); "
            f"re-run `cwstab design --out {design_dir}`"
        )
    pkg = resources.files("cwstab.export") / "templates"
    part = estimator_c(design)
    fam = None if part is None else resources.files(part.package)
    sources = [(n, pkg / n) for n in SOURCES] + (
        [] if part is None or fam is None else [(n, fam / n) for n in part.files]
    )
    for name, template in sources:
        path = Path(design_dir) / name
        if not path.is_file():
            continue  # compile_shared names a missing source
        got = hashlib.sha256(path.read_bytes()).hexdigest()
        want = hashlib.sha256(template.read_bytes()).hexdigest()
        if got != want:
            raise ExportError(
                f"{path}: SHA-256 {got[:16]}… is not that of the source this cwstab exports ({want[:16]}…; "
                f"edited, or from another version); re-run `cwstab design --out {design_dir}`"
            )


def family_files(design_dir: Path) -> list[str]:
    """The estimator family's C files in ``design_dir`` (``cwstab_gains.h``'s ``CWSTAB_ESTIMATOR_*`` includes)."""
    header = Path(design_dir) / "cwstab_gains.h"
    text = header.read_text(encoding="utf-8") if header.is_file() else ""
    return re.findall(r'^#define CWSTAB_ESTIMATOR_\w+ "([\w.]+)"', text, re.MULTILINE)


COMPILED_NAMES = c_variants()
"""The controllers the C export implements: name → constrained variant."""


def compile_libraries(
    design_dir: Path,
    names: list[str] | tuple[str, ...],
    dest: Path,
    *,
    daqp_src: Path | None = None,
    expect: tuple[EstimationMPCDesign, str] | None = None,
) -> dict[str, Path]:
    """Compile the exported C of ``design_dir`` (a copy of it in ``dest``) once per name; name → library.

    The design directory is not written to. Names the C does not implement (the PIDs) raise an
    ExportError; the precision is the header's (float32 unless exported with ``--double``). With
    ``expect = (design, content_hash)`` (design.json's), the C files are first checked to be that
    design's export (:func:`check_exported_c`); the copies compiled are the files checked.
    """
    from cwstab.export.c_build import SOURCES, compile_shared, find_daqp_sources, require_daqp_sources

    design_dir, dest = Path(design_dir), Path(dest)
    header = design_dir / "cwstab_gains.h"
    if not header.is_file():
        raise ExportError(f"{design_dir}: no cwstab_gains.h (run `cwstab design --out {design_dir}`)")
    double = "typedef double cwstab_real_t;" in header.read_text(encoding="utf-8")
    unknown = [n for n in names if n not in COMPILED_NAMES]
    if unknown:
        raise ExportError(f"--c: the exported C implements {', '.join(COMPILED_NAMES)}, not {', '.join(unknown)}")
    csrc = None
    if any(COMPILED_NAMES[n] for n in names):
        csrc = require_daqp_sources(daqp_src) if daqp_src is not None else find_daqp_sources()
        if csrc is None:
            csrc = require_daqp_sources(None)
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("cwstab_gains.h", *SOURCES, *family_files(design_dir)):
        if (design_dir / f).is_file():
            shutil.copy2(design_dir / f, dest / f)
    if expect is not None:
        check_exported_c(dest, *expect)  # the copies: what is compiled is what was checked
    return {n: compile_shared(dest, csrc, double=double, constrained=COMPILED_NAMES[n]) for n in names}


def compiled_controllers(
    design: EstimationMPCDesign,
    design_dir: Path,
    names: list[str] | tuple[str, ...] = tuple(COMPILED_NAMES),
    *,
    daqp_src: Path | None = None,
    build_dir: Path | None = None,
) -> dict[str, CompiledController]:
    """The exported C of ``design_dir`` (``cwstab design --out``) compiled and loaded, one per name.

    For ``cwstab compare --design DIR --c``: the controllers keep their names (the comparison is of
    the same controllers, run by the C). See :func:`compile_libraries`.

    Parameters
    ----------
    design : EstimationMPCDesign
        The design read from ``design_dir/design.json`` (its Ts and checks).
    design_dir : Path
        Holds ``cwstab_gains.h`` and the controller sources.
    names : sequence of str
        Keys of :data:`COMPILED_NAMES`.
    daqp_src : Path, optional
        DAQP's sources (looked up, see :func:`cwstab.export.c_build.find_daqp_sources`).
    build_dir : Path, optional
        Parent of the temporary build directory (default: the system's); the design directory
        itself is not written to.
    """
    stage = Path(tempfile.mkdtemp(prefix="cwstab-c-", dir=build_dir))
    try:
        libs = compile_libraries(design_dir, names, stage, daqp_src=daqp_src)
        # loaded: the files may go
        return {n: CompiledController(lib, design, name=n) for n, lib in libs.items()}
    finally:
        shutil.rmtree(stage, ignore_errors=True)
