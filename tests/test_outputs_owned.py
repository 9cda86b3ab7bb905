"""Issue 19, `--out`: outputs that touch only their own files, never nest, never replace an input.

Each test reproduces one defect found on the `--out` surface (a traceback, data loss or a security
loss on main) and checks the fix: the one-line error and exit 2, or the directory's other files,
inode, mode and owner left as they were. The file-system cases run on a real small tmpfs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import stat
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from cli_helpers import run_cli

from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import CompareResult, run_compare
from cwstab.config import Settings, SimSettings
from cwstab.errors import ExportError
from cwstab.fileio import atomic_write_text, staged_dir
from cwstab.model import RollModel

TINY = {"tiny": {"kind": "weight_steps", "duration_s": 3.0, "times_s": [1.0], "weights_lb": [15.0]}}
CFG = '[scenarios.tiny]\nkind = "weight_steps"\nduration_s = 3.0\ntimes_s = [1.0]\nweights_lb = [15.0]\n'
MANIFEST = ".cwstab-manifest.json"
SET = ["compare.md", "compare_tiny.png", "metrics.csv", "trajectories.csv"]


@pytest.fixture(scope="module")
def result() -> CompareResult:
    settings = dataclasses.replace(Settings(), scenarios=TINY, sim=SimSettings(plant="simple"))
    return run_compare(RollModel(), settings, ["tiny"], ["pid"])


@pytest.fixture
def cfg(tmp_path: Path) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(CFG, encoding="utf-8")
    return p


def _one_line(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cwstab: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def _no_stage(*dirs: Path) -> None:
    for d in dirs:
        left = [p.name for p in d.iterdir() if p.name.startswith((".cwstab-tx-", ".cwstab-stage-", ".cwstab-tmp-"))]
        assert not left, left


def _dir_id(d: Path) -> tuple[int, int, int, int]:
    st = os.stat(d)
    return st.st_ino, st.st_mode, st.st_uid, st.st_gid


@contextlib.contextmanager
def _tmpfs(where: Path, size: str) -> Iterator[Path]:
    where.mkdir()
    try:
        p = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True, text=True
        )
    except OSError as exc:
        pytest.skip(f"cannot run mount ({exc}): the tmpfs cases need root and CAP_SYS_ADMIN")
    if p.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here ({p.stderr.strip()}); needs root and CAP_SYS_ADMIN")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False, capture_output=True)


def test_out_dot_is_staged_beside_the_directory_never_inside(
    tmp_path: Path, cfg: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`cd W/d && cwstab compare ... --out .` hard-linked the stage into itself (ENAMETOOLONG traceback)."""
    d = tmp_path / "d"
    d.mkdir()
    (d / "mine.txt").write_text("mine")
    monkeypatch.chdir(d)
    argv = ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "pid", "--out", "."]
    code, _, err = run_cli(argv, capsys)
    assert code == 0, err
    assert sorted(p.name for p in d.iterdir()) == sorted([MANIFEST, "mine.txt", *SET])
    assert (d / "mine.txt").read_text() == "mine"
    _no_stage(d, tmp_path)


def test_out_dotdot_leaves_the_current_directory_alone(tmp_path: Path, result: CompareResult) -> None:
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("x")
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path / "d")
        write_compare_outputs(result, "..")
    finally:
        os.chdir(cwd)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([MANIFEST, "d", *SET])
    assert [p.name for p in (tmp_path / "d").iterdir()] == ["x"]


def test_output_names_of_255_characters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A legal name of 240-255 characters failed: the stage's and the temporary file's names passed NAME_MAX."""
    for n in (240, 255):
        out = tmp_path / ("d" * n)
        for _ in range(2):  # a new directory, then the existing one
            with staged_dir(out, "t") as stage:
                (stage / "a.txt").write_text("a")
            assert (out / "a.txt").read_text() == "a"
        f = tmp_path / ("f" * (n - 4) + ".csv")
        atomic_write_text(f, "x")
        assert f.read_text() == "x"
    log = tmp_path / ("l" * 251 + ".csv")
    code, _, err = run_cli(["simulate-log", str(log), "--kind", "steps", "--duration", "20"], capsys)
    assert code == 0, err
    assert log.read_text().startswith("time_s")
    _no_stage(tmp_path)


def test_a_symlink_loop_as_out_is_one_line(tmp_path: Path, cfg: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(ExportError, match="symlink loop"), staged_dir(tmp_path / "a"):
        pass
    argv = ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "pid", "--out", str(tmp_path / "a")]
    code, _, err = run_cli(argv, capsys)
    _one_line(code, err, str(tmp_path / "a"), "symlink loop")
    _no_stage(tmp_path)


def test_a_symlink_to_a_directory_keeps_the_files_cwstab_did_not_write(tmp_path: Path, result: CompareResult) -> None:
    """`--out L`, L -> P holding a metrics.csv cwstab did not write: it was replaced, P swapped (750 -> 755)."""
    p = tmp_path / "P"
    p.mkdir(mode=0o750)
    os.chmod(p, 0o750)
    (p / "metrics.csv").write_text("my own metrics\n")
    (p / "notes.txt").write_text("notes\n")
    link = tmp_path / "L"
    link.symlink_to(p)
    before = _dir_id(p)
    with pytest.raises(ExportError, match=r"P/metrics\.csv: exists and is not a file cwstab wrote"):
        write_compare_outputs(result, link)
    assert (p / "metrics.csv").read_text() == "my own metrics\n"
    assert sorted(x.name for x in p.iterdir()) == ["metrics.csv", "notes.txt"]
    assert _dir_id(p) == before
    (p / "metrics.csv").unlink()
    for _ in range(2):  # written, then replaced: notes.txt and the directory itself untouched
        write_compare_outputs(result, link)
        assert sorted(x.name for x in p.iterdir()) == sorted([MANIFEST, "notes.txt", *SET])
        assert (p / "notes.txt").read_text() == "notes\n"
        assert _dir_id(p) == before
        assert link.is_symlink()
    _no_stage(tmp_path, p)


@pytest.mark.parametrize("mode", [0o700, 0o1777, 0o2775])
def test_an_existing_directory_keeps_its_mode_bits_and_owner(tmp_path: Path, result: CompareResult, mode: int) -> None:
    """`mkdir -m 700 P; compare --out P` left P 755; 1777 and 2775 became 755; the owner became root."""
    p = tmp_path / "P"
    p.mkdir()
    os.chmod(p, mode)
    if os.geteuid() == 0:
        os.chown(p, 1234, 4321)
    before = _dir_id(p)
    for _ in range(2):
        write_compare_outputs(result, p)
        assert _dir_id(p) == before
        assert stat.S_IMODE(os.stat(p).st_mode) == mode
    if mode & stat.S_ISGID:  # the files get the directory's group, as files made in it do
        assert {os.stat(p / n).st_gid for n in SET} == {os.stat(p).st_gid}
    _no_stage(tmp_path, p)


def test_a_new_directory_gets_the_umask_mode(tmp_path: Path) -> None:
    mask = os.umask(0o027)
    try:
        with staged_dir(tmp_path / "new" / "out", "t") as stage:
            (stage / "a").write_text("a")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(os.stat(tmp_path / "new" / "out").st_mode) == 0o750


def test_simulate_log_refuses_to_overwrite_its_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`cwstab simulate-log W/m.toml --model W/m.toml` replaced the model it read with the CSV log."""
    m = tmp_path / "m.toml"
    m.write_text("[model]\nJ = 6000.0\nK = 2000.0\nB = 500.0\nTd = 0.1\n")
    before = m.read_bytes()
    code, _, err = run_cli(["simulate-log", str(m), "--model", str(m), "--duration", "20"], capsys)
    _one_line(code, err, str(m), "is also an input")
    assert err.count(str(m)) >= 2  # both the output and the input are named
    assert m.read_bytes() == before
    hard = tmp_path / "hard.toml"
    os.link(m, hard)
    code, _, err = run_cli(["simulate-log", str(hard), "--model", str(m), "--duration", "20"], capsys)
    _one_line(code, err, "is also an input")
    assert m.read_bytes() == before


def test_out_inside_or_equal_to_an_input_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "design"
    d.mkdir()
    for out, needle in ((d / "sub", "inside an input"), (d, "is also an input")):
        code, _, err = run_cli(["compare", "--design", str(d), "--out", str(out)], capsys)
        _one_line(code, err, str(out), str(d), needle)
    assert list(d.iterdir()) == []


def test_convert_refuses_a_hard_link_to_its_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = Path(__file__).parent / "data" / "px4" / "sample_log_small.ulg"
    ulg = tmp_path / "a.ulg"
    shutil.copyfile(src, ulg)
    os.link(ulg, tmp_path / "b.ulg")
    argv = ["convert", str(ulg), "--out", str(tmp_path / "b.ulg"), "--torque-scale", "50", "--from", "0.5", "--to", "5"]
    code, _, err = run_cli(argv, capsys)
    _one_line(code, err, "is also an input")
    assert ulg.read_bytes() == src.read_bytes()


def test_a_mount_point_as_out_is_written_in_place(tmp_path: Path, result: CompareResult) -> None:
    """A mount point as --out: the old swap renamed it (EBUSY traceback); now the set is staged inside it."""
    with _tmpfs(tmp_path / "m", "4m") as m:
        os.chmod(m, 0o750)
        (m / "mine.txt").write_text("mine")
        before = _dir_id(m)
        for _ in range(2):
            write_compare_outputs(result, m)
            assert sorted(x.name for x in m.iterdir()) == sorted([MANIFEST, "mine.txt", *SET])
            assert _dir_id(m) == before
        _no_stage(m, tmp_path)


def test_a_full_disk_is_one_line_and_leaves_the_old_set(
    tmp_path: Path, cfg: Path, result: CompareResult, capsys: pytest.CaptureFixture[str]
) -> None:
    """A full disk (ENOSPC) as --out: a traceback; now one line with the reason, exit 2, the old set kept."""
    with _tmpfs(tmp_path / "m", "64k") as m:
        with staged_dir(m, "compare") as stage:  # a complete old set, small
            for name in ("metrics.csv", "compare.md"):
                (stage / name).write_text(f"old {name}\n")
        (m / "mine.txt").write_text("mine")
        snapshot = {p.name: p.read_bytes() for p in m.iterdir()}
        with pytest.raises(ExportError, match="No space left on device"):
            write_compare_outputs(result, m)  # the 70 kB figure does not fit
        assert {p.name: p.read_bytes() for p in m.iterdir()} == snapshot
        argv = ["compare", "--config", str(cfg), "--scenario", "tiny", "--controller", "pid", "--out", str(m)]
        code, _, err = run_cli(argv, capsys)
        _one_line(code, err, str(m), "No space left on device")
        assert {p.name: p.read_bytes() for p in m.iterdir()} == snapshot
        new = m / "new"
        with pytest.raises(ExportError, match="No space left on device"):
            write_compare_outputs(result, new)
        assert not new.exists()
        _no_stage(m)
