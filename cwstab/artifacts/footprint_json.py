"""``footprint.json``: the MCU flash/RAM figures the firmware build writes into a design directory.

Written by :func:`write_footprint` (called by :func:`cwstab.export.firmware.build_firmware` with
:meth:`~cwstab.export.firmware.FirmwareFootprint.to_dict`), read by :func:`read_footprint` for the
report. Per build: ``flash_bytes`` = text + data, ``ram_bytes`` = data + bss (static: the controller's
whole state, DAQP's workspace included, is in ``cwstab_state_t``), ``heap_bytes`` 0 when the image
links no allocator (``allocator_symbols`` lists any ``malloc``/``free``/``_sbrk``… that ``nm`` finds).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cwstab.errors import ReportError
from cwstab.fileio import atomic_write_text

FOOTPRINT_FILE = "footprint.json"
"""File name inside the design directory."""


def write_footprint(path: Path, doc: dict[str, Any]) -> Path:
    """Write the firmware build's sizes ``doc`` atomically."""
    atomic_write_text(Path(path), json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return Path(path)


def _heap(v: dict[str, Any]) -> str:
    if "allocator_symbols" not in v:  # written before the static workspace: nothing known
        return ""
    syms = list(v["allocator_symbols"])
    return ", heap 0 B (no allocator linked)" if not syms else f", HEAP: allocator linked ({', '.join(syms)})"


def read_footprint(path: Path) -> list[tuple[str, str]]:
    """``(variant, sizes)`` from the firmware build's ``footprint.json``; empty when it was not run."""
    if not path.is_file():
        return []
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        out = [
            (
                f"{doc['target']} {v['name']}",
                f"flash {int(v['flash_bytes'])} B, static RAM {int(v['ram_bytes'])} B ({doc['precision']}){_heap(v)}",
            )
            for v in doc["variants"]
        ]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ReportError(f"{path}: not a footprint written by the firmware build ({exc})") from None
    return out
