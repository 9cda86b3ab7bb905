"""The identify step: test logs → model.toml (+ the identify report directory).

A thin entry over :func:`cwstab.identify.identify_files` (the identification work reshapes its
internals and moves the model.toml format into ``cwstab.artifacts``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from cwstab.identify import IdentResult, IdentSettings, identify_files


def identify_step(
    logs: Sequence[Path | str],
    settings: IdentSettings | None = None,
    *,
    validate: Sequence[Path | str] = (),
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    out: Path | str | None = None,
    report: Path | str | None = None,
) -> IdentResult:
    """Identify J, K, B, Td from ``logs``; write model.toml to ``out`` and the report to ``report`` when given."""
    return identify_files(logs, settings, validate=validate, columns=columns, resample=resample, out=out, report=report)
