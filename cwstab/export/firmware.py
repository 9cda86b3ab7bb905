"""Cross-compile the exported controller for a Cortex-M4F and measure its flash and RAM.

Both variants are built with Debian's ``gcc-arm-none-eabi`` (``-mcpu=cortex-m4 -mfpu=fpv4-sp-d16
-mfloat-abi=hard -Os``, sections garbage-collected) with cwstab's own bare-metal start-up
(``target/startup.c``: vector table, .data/.bss set-up, FPU enable; no C-library start-up) and
linker script (``target/mps2_an386.ld``, the memory map of QEMU's ``mps2-an386`` board). The
footprint image (``target/size_main.c``) initialises the controller and steps it forever; the
processor-in-the-loop image (``target/pil_main.c``, :mod:`cwstab.verify.pil`) adds a UART loop.
``arm-none-eabi-size`` gives text/data/bss: flash = text + data, static RAM = data + bss (the
stack comes on top; the PIL run measures its peak). There is no heap: the link wraps
``malloc``/``calloc``/``realloc``/``free`` to stubs (:data:`~cwstab.export.c_build.NO_HEAP_WRAP`)
and the image is checked to contain no allocator.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from cwstab.artifacts.footprint_json import FOOTPRINT_FILE, write_footprint
from cwstab.errors import ExportError
from cwstab.export.c_build import (
    NO_HEAP_WRAP,
    SOURCES,
    STRICT_FLAGS,
    compile_harness,
    daqp_core_sources,
    daqp_float_flags,
    fetch_daqp_sources,
    find_daqp_sources,
)
from cwstab.export.ldp_compact import compact_ldp, parse_dump
from cwstab.fileio import atomic_write_text

TARGET = "cortex-m4"
ARCH_FLAGS = (
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfpu=fpv4-sp-d16",
    "-mfloat-abi=hard",
    "-Os",
    "-ffunction-sections",
    "-fdata-sections",
    "-fno-schedule-insns2",
    "-fno-optimize-sibling-calls",
    "-fconserve-stack",
    "-fno-tree-loop-distribute-patterns",
    "-fno-caller-saves",
    "-fno-expensive-optimizations",
    "-fno-thread-jumps",
    "-fno-tree-scev-cprop",
    "-fno-tree-forwprop",
    "-fno-move-loop-invariants",
    "-fno-tree-loop-im",
    "-fno-tree-ter",
    "-fno-ipa-modref",
)
"""Cortex-M4F code generation (single-precision FPU, hard-float ABI), optimised for size. The thirteen ``-fno-*``
passes change no arithmetic (no floating-point flag: the same IEEE operations, no contraction under -std=c99) and
only make the code smaller, at a few more instructions per step: 664 B less flash for the two-IMU constrained image
(16 904 -> 16 240 B), 608 B for the one-IMU one (15 328 -> 14 720 B; docs/pil.md, chosen one flag at a time)."""
APT_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "binutils-arm-none-eabi")
"""Debian packages of the cross toolchain."""
CC = "arm-none-eabi-gcc"
SIZE = "arm-none-eabi-size"
NM = "arm-none-eabi-nm"
TARGET_FILES = ("startup.c", "mps2_an386.ld", "size_main.c", "pil_main.c", "ldp_dump.c")
"""The bare-metal sources in ``cwstab/export/target``."""
ALLOCATOR_SYMBOLS = frozenset({"malloc", "calloc", "realloc", "free", "_malloc_r", "_free_r", "_calloc_r", "_sbrk"})
"""Symbols whose presence in an image would mean a heap."""


@dataclass(frozen=True)
class VariantFootprint:
    """Sizes of one variant, bytes.

    Attributes
    ----------
    name : str
        ``mpc_unconstrained`` or ``mpc_constrained``.
    text, data, bss : int
        ``arm-none-eabi-size`` of the linked image (start-up, controller, DAQP, libc/libgcc parts).
    controller_text : int
        Text of ``cwstab_controller.o`` alone (code + the gains, which are ``static const``).
    state_bytes : int
        ``sizeof(cwstab_state_t)`` (included in bss).
    allocator : tuple of str
        Allocator symbols found in the image (empty: no heap).
    """

    name: str
    text: int
    data: int
    bss: int
    controller_text: int
    state_bytes: int = 0
    allocator: tuple[str, ...] = ()

    @property
    def flash(self) -> int:
        """Flash use: text + data, bytes."""
        return self.text + self.data

    @property
    def ram(self) -> int:
        """Static RAM: data + bss, bytes (no heap; the stack is measured by the PIL run)."""
        return self.data + self.bss


@dataclass(frozen=True)
class FirmwareFootprint:
    """Result of :func:`build_firmware`.

    Attributes
    ----------
    target : str
        ``cortex-m4``.
    compiler : str
        ``arm-none-eabi-gcc --version`` first line.
    precision : str
        ``float`` or ``double`` (from ``cwstab_gains.h``).
    variants : tuple of VariantFootprint
        Unconstrained, then constrained.
    build_dir : Path
        Where the objects and images are.
    """

    target: str
    compiler: str
    precision: str
    variants: tuple[VariantFootprint, ...]
    build_dir: Path

    def to_dict(self) -> dict[str, object]:
        """The measured sizes as plain data (what ``footprint.json`` holds)."""
        return {
            "target": self.target,
            "compiler": self.compiler,
            "precision": self.precision,
            "flags": " ".join(ARCH_FLAGS),
            "variants": [
                {
                    "name": v.name,
                    "flash_bytes": v.flash,
                    "ram_bytes": v.ram,
                    "heap_bytes": 0 if not v.allocator else None,
                    "text": v.text,
                    "data": v.data,
                    "bss": v.bss,
                    "state_bytes": v.state_bytes,
                    "controller_text": v.controller_text,
                    "allocator_symbols": list(v.allocator),
                }
                for v in self.variants
            ],
        }

    def __str__(self) -> str:
        lines = [f"{self.target} ({self.compiler}; {self.precision}; -Os, own start-up, --gc-sections):"]
        for v in self.variants:
            heap = "no heap" if not v.allocator else f"ALLOCATOR LINKED: {', '.join(v.allocator)}"
            lines.append(
                f"  {v.name}: flash {v.flash} B (text {v.text} + data {v.data}), static RAM {v.ram} B "
                f"(data + bss; state {v.state_bytes} B; {heap}); cwstab_controller.o text {v.controller_text} B"
            )
        return "\n".join(lines)


def ensure_cross_compiler(*, install: bool = True) -> str:
    """Path of ``arm-none-eabi-gcc``; installed with apt-get (as root) when missing and ``install``."""
    found = shutil.which(CC)
    if found is None and install and shutil.which("apt-get") and os.geteuid() == 0:
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", *APT_PACKAGES]):
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
            if proc.returncode != 0:
                raise ExportError(f"{' '.join(cmd)} failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
        found = shutil.which(CC)
    if found is None:
        raise ExportError(f"{CC} not found: install it with `apt-get install {' '.join(APT_PACKAGES)}`")
    return found


def _run(cmd: list[str], what: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ExportError(f"{what}: {' | '.join((proc.stderr or proc.stdout).strip().splitlines()[:6])}")
    return proc.stdout


def _size(paths: list[Path]) -> list[tuple[int, int, int]]:
    """(text, data, bss) per file; the image's reserved ``.stack`` section is not counted in bss."""
    rows = []
    for p in paths:
        out = _run([SIZE, "-A", str(p)], "arm-none-eabi-size")
        sec: dict[str, int] = {}
        for line in out.splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
                sec[parts[0]] = sec.get(parts[0], 0) + int(parts[1])
        text = sum(v for k, v in sec.items() if k.startswith((".text", ".rodata", ".ARM.exidx", ".vectors")))
        data = sum(v for k, v in sec.items() if k.startswith(".data"))
        bss = sum(v for k, v in sec.items() if k.startswith((".bss", "COMMON")))
        rows.append((text, data, bss))
    return rows


def allocator_symbols(elf: Path) -> tuple[str, ...]:
    """Allocator symbols (:data:`ALLOCATOR_SYMBOLS`) defined or referenced in ``elf``."""
    out = _run([NM, str(elf)], f"{NM} {elf.name}")
    names = {line.split()[-1] for line in out.splitlines() if line.strip()}
    return tuple(sorted(names & ALLOCATOR_SYMBOLS))


def target_sources(dest: Path) -> dict[str, Path]:
    """Copy :data:`TARGET_FILES` to ``dest``; name → path."""
    pkg = resources.files("cwstab.export") / "target"
    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for name in TARGET_FILES:
        (dest / name).write_text((pkg / name).read_text(encoding="utf-8"), encoding="utf-8")
        out[name] = dest / name
    return out


def is_double_header(out_dir: Path) -> bool:
    """Whether ``out_dir/cwstab_gains.h`` was generated with ``--double``."""
    return "typedef double cwstab_real_t;" in (Path(out_dir) / "cwstab_gains.h").read_text(encoding="utf-8")


def cross_build(
    out_dir: Path, csrc: Path | None, main_c: Path, build: Path, *, constrained: bool, cc: str = CC
) -> tuple[Path, Path]:
    """Compile and link ``main_c`` with the controller of ``out_dir`` for the Cortex-M4F.

    Returns
    -------
    (Path, Path)
        The ELF image and the controller's object.
    """
    out_dir, build = Path(out_dir), Path(build)
    if not (out_dir / "cwstab_gains.h").is_file() or not (out_dir / SOURCES[1]).is_file():
        raise ExportError(f"{out_dir}: expected cwstab_gains.h and {SOURCES[1]} (run `cwstab design --out`)")
    double = is_double_header(out_dir)
    tgt = target_sources(build / "target")
    build.mkdir(parents=True, exist_ok=True)
    prec = [] if double else ["-DDAQP_SINGLE_PRECISION"]
    inc = ["-I", str(out_dir)]
    if constrained:
        if csrc is None:
            raise ExportError("the constrained controller needs the DAQP C sources")
        inc += ["-DCWSTAB_CONSTRAINED=1", "-DCWSTAB_NO_HEAP", *prec, "-I", str(csrc / "include")]
    if constrained:
        assert csrc is not None
        ldp = precompute_ldp(out_dir, csrc, tgt["ldp_dump.c"], build, double=double)
        inc += ["-I", str(ldp.parent), f'-DCWSTAB_QP_LDP_FILE="{ldp.name}"']
    strict = [cc, *STRICT_FLAGS, *ARCH_FLAGS, *inc]
    ctrl, main, start = build / "cwstab_controller.o", build / f"{main_c.stem}.o", build / "startup.o"
    _run([*strict, "-c", str(out_dir / SOURCES[1]), "-o", str(ctrl)], f"{build.name}: {SOURCES[1]}")
    _run([*strict, "-c", str(main_c), "-o", str(main)], f"{build.name}: {main_c.name}")
    # startup.c holds memcpy/memmove/memset: their loops must not become calls to themselves
    no_libcall = "-fno-tree-loop-distribute-patterns"
    _run([cc, *STRICT_FLAGS, *ARCH_FLAGS, no_libcall, "-c", str(tgt["startup.c"]), "-o", str(start)], "startup.c")
    objs = [start, main, ctrl]
    if constrained:
        assert csrc is not None
        lean = build / "cwstab_daqp_lean.o"
        _run([*strict, "-c", str(out_dir / SOURCES[2]), "-o", str(lean)], f"{build.name}: {SOURCES[2]}")
        objs.append(lean)
        dflags = [*ARCH_FLAGS, *prec, *([] if double else daqp_float_flags(out_dir)), "-I", str(csrc / "include")]
        for src in daqp_core_sources(csrc):
            obj = build / f"daqp_{src.stem}.o"
            _run([cc, "-std=c99", *dflags, "-c", str(src), "-o", str(obj)], f"DAQP {src.name}")
            objs.append(obj)
    elf = build / f"{main_c.stem}.elf"
    link = [cc, *ARCH_FLAGS, "-nostartfiles", "-specs=nano.specs", "-T", str(tgt["mps2_an386.ld"])]
    link += ["-Wl,--gc-sections", *NO_HEAP_WRAP]
    _run([*link, *map(str, objs), "-lm", "-o", str(elf)], f"{build.name}: link")
    return elf, ctrl


LDP_FILE = "cwstab_qp_ldp.h"
"""The precomputed LDP of the target build (written by :func:`precompute_ldp`)."""


def precompute_ldp(out_dir: Path, csrc: Path, dump_c: Path, build: Path, *, double: bool) -> Path:
    """Form the QP's LDP on the host with DAQP (``target/ldp_dump.c``) and write :data:`LDP_FILE` into ``build``.

    The target's ``cwstab_init`` copies it (``-DCWSTAB_QP_LDP_FILE``) instead of running DAQP's
    set-up code, which then is not in the image.
    """
    # the host build works on a copy of the exported files, so nothing lands in the design directory
    src = Path(build) / "ldp-src"
    src.mkdir(parents=True, exist_ok=True)
    for f in Path(out_dir).glob("cwstab_*"):
        if f.is_file():
            shutil.copyfile(f, src / f.name)
    dense = _dump_ldp(src, csrc, dump_c, build, double=double)
    nq, m = (int(v) for v in re.findall(r"CWSTAB_QP_N != (\d+) \|\| CWSTAB_QP_M != (\d+)", dense)[0])
    nc = (m - nq) // 2
    text, compact = compact_ldp(dense, nq - nc, nc)
    if compact:
        # the compact form expanded by the controller's own cwstab_init on the host must be the dump, bit for bit
        check = Path(build) / "ldp-check"
        check.mkdir(parents=True, exist_ok=True)
        for f in src.glob("cwstab_*"):
            if f.is_file():
                shutil.copyfile(f, check / f.name)
        atomic_write_text(check / LDP_FILE, text)
        gains = check / "cwstab_gains.h"
        gains.write_text(gains.read_text(encoding="utf-8") + f'\n#define CWSTAB_QP_LDP_FILE "{LDP_FILE}"\n')
        again = _dump_ldp(check, csrc, dump_c, build, double=double)
        if parse_dump(again) != parse_dump(dense):
            text = dense  # cannot happen (the form is checked value by value); the dense copy is always right
    dest = Path(build) / LDP_FILE
    atomic_write_text(dest, text)
    return dest


def _dump_ldp(src: Path, csrc: Path, dump_c: Path, build: Path, *, double: bool) -> str:
    """Compile ``target/ldp_dump.c`` with the controller in ``src`` on the host and return what it prints."""
    exe = compile_harness(src, csrc, dump_c, double=double, constrained=True, daqp_cache=Path(build) / "host-daqp")
    proc = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise ExportError(f"{dump_c.name}: {proc.stderr.strip() or 'failed'}")
    return proc.stdout


def build_firmware(
    out_dir: Path, daqp_src: Path | None = None, *, variants: Mapping[str, bool], install: bool = True
) -> FirmwareFootprint:
    """Cross-compile the controller in ``out_dir`` (both variants) into ``out_dir/firmware``.

    Parameters
    ----------
    out_dir : Path
        A ``cwstab design`` output (``cwstab_gains.h`` and the controller sources).
    daqp_src : Path, optional
        DAQP sources; looked up (:func:`cwstab.export.c_build.find_daqp_sources`) or, if not
        found, fetched from PyPI into ``out_dir/firmware/daqp-src``.
    variants : mapping of str to bool
        The C variants to build: name (its build folder and footprint entry) → constrained (the QP build)
        or not; the exported controllers' (:func:`cwstab.controllers.registry.c_variants`).
    install : bool
        Install the cross compiler with apt-get when it is missing.
    """
    out_dir = Path(out_dir)
    header = out_dir / "cwstab_gains.h"
    if not header.is_file() or not (out_dir / SOURCES[1]).is_file():
        raise ExportError(f"{out_dir}: expected cwstab_gains.h and {SOURCES[1]} (run `cwstab design --out`)")
    double = is_double_header(out_dir)
    build = out_dir / "firmware"
    build.mkdir(exist_ok=True)
    csrc = find_daqp_sources(daqp_src) or fetch_daqp_sources(build / "daqp-src")
    cc = ensure_cross_compiler(install=install)
    compiler = _run([cc, "--version"], CC).splitlines()[0]
    tgt = target_sources(build / "target")
    footprints = []
    for name, constrained in variants.items():
        elf, ctrl = cross_build(out_dir, csrc, tgt["size_main.c"], build / name, constrained=constrained, cc=cc)
        (text, data, bss), (ctext, _, _) = _size([elf, ctrl])
        state = _symbol_size(elf, "cwstab_fw_state")
        footprints.append(
            VariantFootprint(
                name=name,
                text=text,
                data=data,
                bss=bss,
                controller_text=ctext,
                state_bytes=state,
                allocator=allocator_symbols(elf),
            )
        )
    result = FirmwareFootprint(
        target=TARGET,
        compiler=compiler,
        precision="double" if double else "float",
        variants=tuple(footprints),
        build_dir=build,
    )
    write_footprint(out_dir / FOOTPRINT_FILE, result.to_dict())
    return result


def _symbol_size(elf: Path, symbol: str) -> int:
    """Size in bytes of ``symbol`` in ``elf`` (0 if absent)."""
    out = _run([NM, "-S", str(elf)], f"{NM} -S {elf.name}")
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] == symbol:
            return int(parts[1], 16)
    return 0
