"""``cwstab fetch-daqp``: the CLI command `make daqp` runs (no argparse entry point of its own in make)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cwstab.cli import main


def test_an_existing_unpack_is_kept_and_named(
    daqp_src: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dest = tmp_path / "daqp"
    shutil.copytree(daqp_src, dest / "csrc")
    before = sorted(p.relative_to(dest) for p in dest.rglob("*"))
    with pytest.raises(SystemExit) as info:
        main(["fetch-daqp", str(dest)])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == str(dest / "csrc")
    assert sorted(p.relative_to(dest) for p in dest.rglob("*")) == before


def test_make_fetches_through_the_cli() -> None:
    mk = (Path(__file__).parents[1] / "mk" / "daqp.mk").read_text()
    assert "cwstab fetch-daqp $(DAQP_SRC)" in mk
    assert "python -m cwstab" not in mk
