"""Shared helper of the CLI tests: run ``cwstab`` in-process and capture what it printed."""

from __future__ import annotations

import pytest

from cwstab.cli import main


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``cwstab argv``; return (exit code, stdout, stderr)."""
    code = 0
    try:
        main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


TINY_CONFIG = """
[scenarios.tiny]
kind = "weight_steps"
duration_s = 6.0
times_s = [1.0]
weights_lb = [15.0]
"""
"""A config with one short scenario, ``tiny`` (a 15 lb step at 1 s, 6 s long): the CLI compare tests' run."""
