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
