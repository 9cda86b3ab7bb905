"""Atomic output helpers: complete files with normal permissions, or nothing."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from cwstab.errors import ExportError
from cwstab.fileio import atomic_write_text, ensure_writable_dir, staged_dir


def test_atomic_write_gives_the_usual_file_mode(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(mask)
    assert (tmp_path / "a.txt").read_text() == "x"
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_staged_dir_moves_nothing_when_the_body_fails(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("previous")

    def fail_half_way() -> None:
        with staged_dir(out) as stage:
            (stage / "old.txt").write_text("half")
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert [p.name for p in out.iterdir()] == ["old.txt"]
    assert (out / "old.txt").read_text() == "previous"


def test_output_under_a_regular_file_is_an_export_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(ExportError, match="cannot create output directory"):
        ensure_writable_dir(tmp_path / "file" / "sub")
