"""``footprint.json``: the MCU flash/RAM figures the firmware build writes into a design directory.

The reader is here; the writer is still :func:`cwstab.export.firmware.build_firmware` (the embedded
work moves it next to this reader).
"""

from __future__ import annotations

import json
from pathlib import Path

from cwstab.errors import ReportError

FOOTPRINT_FILE = "footprint.json"
"""File name inside the design directory."""


def read_footprint(path: Path) -> list[tuple[str, str]]:
    """``(variant, sizes)`` from the firmware build's ``footprint.json``; empty when it was not run."""
    if not path.is_file():
        return []
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        out = [
            (
                f"{doc['target']} {v['name']}",
                f"flash {int(v['flash_bytes'])} B, static RAM {int(v['ram_bytes'])} B ({doc['precision']})",
            )
            for v in doc["variants"]
        ]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ReportError(f"{path}: not a footprint written by the firmware build ({exc})") from None
    return out
