"""Identification of the roll model (J, K, B, Td) from test logs, with uncertainty.

Entry point: :func:`identify`; output file: :func:`cwstab.artifacts.model_toml.write_model_toml` (the identify step);
Markdown report: :func:`cwstab.identify.report.write_report`.
"""

from __future__ import annotations

from cwstab.identify.core import identify
from cwstab.identify.files import identify_files
from cwstab.identify.result import IdentResult, IdentSettings, LogFit, ParamEstimate

__all__ = ["IdentResult", "IdentSettings", "LogFit", "ParamEstimate", "identify", "identify_files"]
