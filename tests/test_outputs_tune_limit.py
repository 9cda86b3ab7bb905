"""Issue 19, `--out` of `cwstab tune` and `cwstab limit`: the same output-path check as the other commands.

Before, both only refused an existing file as ``--out``: a symlink loop, a path under a file or a
dangling symlink was found only after the work (limit printed its whole table first; tune opened and
filled its storage), and neither compared ``--out`` with its inputs. Now both call
:func:`cwstab.outpath.check_output_path` with their inputs (``--model``, ``--config``, and tune's
sqlite storage file) before anything is computed or opened, and write through the staging of
:mod:`cwstab.staging` (only their own files replaced, the directory's inode and mode kept). The
property test mirrors tests/test_fuzz_outputs.py for random hostile ``--out`` shapes.
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

import pytest
from cli_helpers import run_cli
from fuzz_support import budget, record, run_main
from hypothesis import given
from hypothesis import strategies as st

MODEL = "[model]\nJ = 6374.5\nK = 25489.0\nB = 3000.0\nTd = 1.0\n"
CFG = "[wing]\ntau_max_Nm = 800.0\n"
LIMIT_FAST = ["limit", "--scenario", "step_15lb", "--reaction", "0"]


def _inputs(root: Path) -> tuple[Path, Path, Path]:
    """A model.toml, a config and a sqlite storage path (not created) under ``root``."""
    model, cfg = root / "m.toml", root / "c.toml"
    model.write_text(MODEL, encoding="utf-8")
    cfg.write_text(CFG, encoding="utf-8")
    return model, cfg, root / "t.db"


def _argv(cmd: str, model: Path, cfg: Path, db: Path, out: Path | str) -> list[str]:
    common = ["--model", str(model), "--config", str(cfg), "--out", str(out)]
    if cmd == "limit":
        return [*LIMIT_FAST, *common]
    return ["tune", "--storage", f"sqlite:///{db}", "--trials", "1", "--check-samples", "1", *common]


def _one_line_before_work(code: int, out: str, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert out == "", out  # refused before any work: nothing computed, nothing printed


def _shape(root: Path, kind: str, model: Path, cfg: Path, db: Path) -> tuple[Path, str]:
    """An --out path of ``kind`` under ``root`` and a fragment its one-line error must hold."""
    if kind == "loop":
        (root / "la").symlink_to(root / "lb")
        (root / "lb").symlink_to(root / "la")
        return root / "la", "symlink loop"
    if kind == "under a file":
        return cfg / "sub", "lies under a file"
    if kind == "dangling":
        (root / "dang").symlink_to(root / "nowhere" / "deeper")
        return root / "dang", "dangling symlink"
    if kind == "the config":
        return cfg, "must be a directory"
    if kind == "a link to the model":
        (root / "lm").symlink_to(model)
        return root / "lm", "must be a directory"
    if kind == "the storage":
        db.write_bytes(b"")
        return db, "must be a directory"
    raise AssertionError(kind)


SHAPES = ["loop", "under a file", "dangling", "the config", "a link to the model", "the storage"]


@pytest.mark.parametrize("cmd", ["limit", "tune"])
@pytest.mark.parametrize("kind", SHAPES)
def test_out_is_checked_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: str, kind: str
) -> None:
    """`limit --out LOOP` printed its table and then failed; `tune --out LOOP` created and filled its storage."""
    model, cfg, db = _inputs(tmp_path)
    out, needle = _shape(tmp_path, kind, model, cfg, db)
    code, stdout, err = run_cli(_argv(cmd, model, cfg, db, out), capsys)
    _one_line_before_work(code, stdout, err, needle)
    assert model.read_text(encoding="utf-8") == MODEL
    assert cfg.read_text(encoding="utf-8") == CFG
    if kind != "the storage":
        assert not db.exists()  # tune never opened its storage
    else:
        assert db.read_bytes() == b""


def test_out_under_the_model_or_a_hard_link_of_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Under the model file (tune) or a hard link of it (limit): refused before work, the storage never opened."""
    model, cfg, db = _inputs(tmp_path)
    d = tmp_path / "d"
    d.mkdir()
    code, stdout, err = run_cli(_argv("tune", model, cfg, db, model / "x"), capsys)
    _one_line_before_work(code, stdout, err, "lies under a file")
    os.link(model, d / "hard.toml")
    code, stdout, err = run_cli(_argv("limit", model, cfg, db, d / "hard.toml"), capsys)
    _one_line_before_work(code, stdout, err, "must be a directory")
    assert not db.exists()


def test_limit_out_keeps_foreign_files_and_the_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Through a symlink to a user's directory: their limit.csv is refused, their other files and the mode kept."""
    model, cfg, db = _inputs(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    os.chmod(mine, 0o700)
    (mine / "limit.csv").write_bytes(b"my own table\n")
    (mine / "notes.txt").write_bytes(b"notes\n")
    link = tmp_path / "link"
    link.symlink_to(mine)
    code, _, err = run_cli(_argv("limit", model, cfg, db, link), capsys)
    assert code == 2, err
    assert err.strip().count("\n") == 0, err
    assert "exists and is not a file cwstab wrote" in err, err
    assert (mine / "limit.csv").read_bytes() == b"my own table\n"
    (mine / "limit.csv").unlink()
    ino = os.stat(mine).st_ino
    code, stdout, err = run_cli(_argv("limit", model, cfg, db, link), capsys)
    assert code == 0, err
    assert "wrote 3 files" in stdout
    assert sorted(p.name for p in mine.iterdir()) == [
        ".cwstab-manifest.json",
        "limit.csv",
        "limit.md",
        "limit_trajectories.csv",
        "notes.txt",
    ]
    assert (mine / "notes.txt").read_bytes() == b"notes\n"
    st_ = os.stat(mine)
    assert (st_.st_ino, stat.S_IMODE(st_.st_mode)) == (ino, 0o700)
    assert link.is_symlink()


@st.composite
def _hostile(draw: st.DrawFn) -> list[tuple[str, str]]:
    """A chain of path steps: each a symlink hop or a path element, ending at one of the refused shapes."""
    base = draw(st.sampled_from(SHAPES))
    hops = draw(st.lists(st.sampled_from(["link", "dotdir"]), max_size=3))
    return [("base", base), *(("wrap", h) for h in hops)]


@budget(quick=6, long=200)
@given(chain=_hostile(), cmd=st.sampled_from(["limit", "tune"]))
def test_hostile_out_paths_are_one_line_and_touch_nothing(chain: list[tuple[str, str]], cmd: str) -> None:
    """Random --out shapes wrapped in symlinks: one line, exit 2, no work, every input byte-identical."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        model, cfg, db = _inputs(root)
        out, _ = _shape(root, chain[0][1], model, cfg, db)
        for i, (_, hop) in enumerate(chain[1:]):
            if hop == "link":
                nxt = root / f"hop{i}"
                nxt.symlink_to(out)
                out = nxt
            else:
                out = Path(f"{out}/.")  # the same path, spelled through '.'
        before = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file() and not p.is_symlink()}
        try:
            code, stdout, err = run_main(_argv(cmd, model, cfg, db, out))
        except Exception as exc:  # a foreign exception: recorded, then the test fails
            record("test_hostile_out_paths_are_one_line_and_touch_nothing", exc)
            raise
        record("test_hostile_out_paths_are_one_line_and_touch_nothing")
        _one_line_before_work(code, stdout, err)
        after = {p.name: p.read_bytes() for p in root.iterdir() if p.is_file() and not p.is_symlink()}
        assert after == before
        assert not list(root.rglob(".cwstab-*"))
