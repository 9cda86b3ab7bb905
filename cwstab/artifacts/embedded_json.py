"""``embedded.json``: what one design measured on the target (footprint, iteration bound, processor in the loop).

Written by :func:`write_embedded` (``cwstab design --target cortex-m4``, which ``make report`` runs
when arm-none-eabi-gcc is installed, into the design directory; and ``make pil`` into
``build/pil``); read back by :func:`read_embedded` for design.md and the report's "On the target"
section. Layout (JSON object):

``model``, ``design_hash``, ``settings_digest``
    Which design (the model file or ``nominal``; design.json's content hash; the settings digest).
``footprint``
    :meth:`cwstab.export.firmware.FirmwareFootprint.to_dict` (flash = text + data, static RAM =
    data + bss, ``heap_bytes`` 0 when the image links no allocator, ``allocator_symbols``).
``qp_iterations``
    :meth:`cwstab.verify.qp_bound.IterationBound.to_dict` (per source: scenarios, ensemble, box).
``pil``
    The PIL run (:func:`cwstab.verify.pil.run_pil_suite`): target, assumed clock and CPI, one
    summary per (build, scenario), the instructions-per-iteration fit; or null, with
``pil_not_measured``
    why (e.g. no qemu-system-arm) and how to get it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cwstab.errors import ReportError
from cwstab.fileio import atomic_write_text

EMBEDDED_FILE = "embedded.json"
"""File name (in a design directory or a ``make pil`` output)."""


@dataclass(frozen=True)
class BuildSize:
    """One build's footprint, bytes."""

    name: str
    flash: int
    ram: int
    heap: int | None
    """0 when no allocator is linked; None when the image links one (a heap)."""
    allocator: tuple[str, ...]
    state: int


@dataclass(frozen=True)
class SourceIterations:
    """Cold-start DAQP iterations over the states of one source."""

    name: str
    n_states: int
    worst: int
    p99: float | None
    median: float | None
    failed: int
    note: str


@dataclass(frozen=True)
class PilRow:
    """One PIL closed-loop run."""

    variant: str
    scenario: str
    err_per_tau_max: float
    insn_median: int
    insn_max: int
    us_max: float
    iterations_max: int
    rejected: int
    fallbacks: int
    stack: int


@dataclass(frozen=True, eq=False)
class Embedded:
    """:data:`EMBEDDED_FILE` read back (see the module docstring)."""

    path: Path
    model: str
    design_hash: str
    target: str
    compiler: str
    precision: str
    flags: str
    sizes: tuple[BuildSize, ...]
    n_states: int
    worst_iterations: int
    iteration_cap: int
    cap_ok: bool
    cap_margin: float
    sources: tuple[SourceIterations, ...]
    pil_target: str
    clock_hz: float
    cpi: float
    pil: tuple[PilRow, ...]
    fit: dict[str, float] | None
    pil_not_measured: str

    def stack(self, variant: str) -> int | None:
        """Peak stack of ``variant`` over its PIL runs, bytes (None without a PIL run)."""
        vals = [r.stack for r in self.pil if r.variant == variant]
        return max(vals) if vals else None


def write_embedded(path: Path, doc: dict[str, Any]) -> Path:
    """Write ``doc`` (the layout of the module docstring) atomically; check it reads back."""
    text = json.dumps(doc, indent=2, sort_keys=True, allow_nan=False) + "\n"
    parse_embedded(json.loads(text), Path(path))
    atomic_write_text(Path(path), text)
    return Path(path)


def read_embedded(path: Path) -> Embedded | None:
    """The target figures in ``path``; None when the file does not exist (the target was not measured).

    Raises
    ------
    ReportError
        The file exists but is not an embedded.json (names the file and the key).
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: not an embedded.json written by cwstab ({exc})") from None
    return parse_embedded(doc, path)


def _opt(v: Any) -> float | None:
    return None if v is None else float(v)


def parse_embedded(doc: Any, path: Path) -> Embedded:
    """:class:`Embedded` from the parsed JSON ``doc`` (ReportError naming ``path`` and the missing key)."""
    key = "?"
    try:
        key = "footprint"
        fp = doc["footprint"]
        sizes = tuple(
            BuildSize(
                str(v["name"]),
                int(v["flash_bytes"]),
                int(v["ram_bytes"]),
                None if v["heap_bytes"] is None else int(v["heap_bytes"]),
                tuple(str(s) for s in v["allocator_symbols"]),
                int(v["state_bytes"]),
            )
            for v in fp["variants"]
        )
        key = "qp_iterations"
        b = doc["qp_iterations"]
        sources = tuple(
            SourceIterations(
                str(s["name"]),
                int(s["n_states"]),
                int(s["worst_iterations"]),
                _opt(s["p99_iterations"]),
                _opt(s["median_iterations"]),
                int(s["failed_solves"]),
                str(s["note"]),
            )
            for s in b["sources"]
        )
        key = "pil"
        pil = doc["pil"]
        rows: tuple[PilRow, ...] = ()
        fit = None
        pil_target, clock, cpi = "", math.nan, math.nan
        if pil is not None:
            pil_target, clock, cpi = str(pil["target"]), float(pil["clock_hz_assumed"]), float(pil["cpi_assumed"])
            rows = tuple(
                PilRow(
                    str(r["variant"]),
                    str(r["scenario"]),
                    float(r["max_abs_tau_error_per_tau_max"]),
                    int(r["instructions_median"]),
                    int(r["instructions_max"]),
                    float(r["us_max_estimate"]),
                    int(r["iterations_max"]),
                    int(r["rejected"]),
                    int(r["qp_fallbacks"]),
                    int(r["stack_peak_bytes"]),
                )
                for r in pil["runs"]
            )
            f = pil.get("instructions_per_iteration")
            fit = None if f is None else {k: float(v) for k, v in f.items()}
        key = "model"
        return Embedded(
            path=path,
            model=str(doc["model"]),
            design_hash=str(doc.get("design_hash", "")),
            target=str(fp["target"]),
            compiler=str(fp["compiler"]),
            precision=str(fp["precision"]),
            flags=str(fp["flags"]),
            sizes=sizes,
            n_states=int(b["n_states"]),
            worst_iterations=int(b["worst_iterations"]),
            iteration_cap=int(b["iteration_cap"]),
            cap_ok=bool(b["cap_ok"]),
            cap_margin=float(b["cap_margin_required"]),
            sources=sources,
            pil_target=pil_target,
            clock_hz=clock,
            cpi=cpi,
            pil=rows,
            fit=fit,
            pil_not_measured=str(doc.get("pil_not_measured") or ""),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ReportError(f"{path}: {key}: not as cwstab writes embedded.json ({type(exc).__name__}: {exc})") from None


__all__ = ["EMBEDDED_FILE", "BuildSize", "Embedded", "PilRow", "SourceIterations", "read_embedded", "write_embedded"]
