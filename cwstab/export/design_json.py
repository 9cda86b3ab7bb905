"""Moved to :mod:`cwstab.artifacts.design_json` (one module per file format); kept as an alias for old imports."""

from cwstab.artifacts.design_json import (
    FORMAT,
    VERSION,
    canonical_json,
    content_hash,
    design_to_json,
    dumps_design,
    read_design_json,
    write_design_json,
)

__all__ = [
    "FORMAT",
    "VERSION",
    "canonical_json",
    "content_hash",
    "design_to_json",
    "dumps_design",
    "read_design_json",
    "write_design_json",
]
