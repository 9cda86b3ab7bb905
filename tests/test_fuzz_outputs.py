"""Property of `--out` (issue 19): a run, or a run killed at a random moment, touches only cwstab's own files.

For random pre-existing contents of the output directory (files cwstab did not write, some with
the names of its outputs; files it wrote and the user edited since; another command's set), random
modes (sticky and setgid included) and owners (when root can chown), a :func:`staged_dir` commit —
the writer of every command's output set — leaves every file cwstab does not own byte-identical
with its mode, and the directory's inode, mode and owner unchanged; it either replaces exactly its
own set or refuses with the one-line ExportError when a name of the new set is taken. A process
killed with SIGKILL at a random moment of a loop of commits leaves the same guarantees, and the
next run leaves one complete set. The quick profile runs a few examples in make test; CWSTAB_FUZZ=long
runs more (make fuzz).
"""

from __future__ import annotations

import os
import re
import resource
import signal
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fuzz_support import budget, record
from hypothesis import given
from hypothesis import strategies as st

from cwstab.errors import ExportError
from cwstab.fileio import MANIFEST, staged_dir, sweep_stale_stages

OUTPUTS = ["metrics.csv", "compare.md", "fig.png", "figures"]
"""Names a set may hold ("figures" is a directory with a file in it)."""
OTHER = ["design.json", "design.md"]
"""Another command's set (kind "other") in the same directory."""
FOREIGN = [*OUTPUTS, "notes.txt", ".hidden", "data.bin", "sub"]
MODES = [0o700, 0o750, 0o755, 0o1777, 0o2775, 0o3770]
OWNERS = [(0, 0), (1234, 4321), (65534, 65534)]


def _write_set(root: Path, names: list[str] | set[str], tag: bytes) -> None:
    for n in sorted(names):
        if n == "figures":
            (root / n).mkdir()
            (root / n / "a.png").write_bytes(tag + b" figure")
        else:
            (root / n).write_bytes(tag + b" " + n.encode())


def _snapshot(root: Path, skip: set[str]) -> dict[str, tuple[bytes | None, int]]:
    """Every path under ``root`` whose top-level name is not in ``skip``: (bytes or None for a directory, mode)."""
    out: dict[str, tuple[bytes | None, int]] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        top = rel.split("/")[0]
        if top in skip or top.startswith(".cwstab-tx-"):  # cwstab's own: its set, its manifest, a killed stage
            continue
        out[rel] = (None if p.is_dir() else p.read_bytes(), stat.S_IMODE(os.lstat(p).st_mode))
    return out


def _dir_id(d: Path) -> tuple[int, int, int, int]:
    s = os.stat(d)
    return s.st_ino, s.st_mode, s.st_uid, s.st_gid


def _prepare(out: Path, data: st.DataObject) -> tuple[set[str], set[str]]:
    """A directory as a user may hand it to --out; returns (cwstab's own entries, entries the user edited)."""
    previous = data.draw(st.sets(st.sampled_from(OUTPUTS)), label="previous set")
    other = data.draw(st.sets(st.sampled_from(OTHER)), label="other command's set")
    if previous:
        with staged_dir(out, "k") as stage:
            _write_set(stage, previous, b"old")
    if other:
        with staged_dir(out, "other") as stage:
            _write_set(stage, other, b"other")
    out.mkdir(exist_ok=True)
    os.chmod(out, data.draw(st.sampled_from(MODES), label="mode"))
    if os.geteuid() == 0:
        os.chown(out, *data.draw(st.sampled_from(OWNERS), label="owner"))
    files = sorted(previous - {"figures"})
    edited = data.draw(st.sets(st.sampled_from(files)), label="edited by the user") if files else set()
    for n in edited:
        (out / n).write_bytes(b"the user's edit")
    foreign = data.draw(st.dictionaries(st.sampled_from(FOREIGN), st.binary(max_size=32), max_size=4), label="foreign")
    for n, content in foreign.items():
        if os.path.lexists(out / n):
            continue
        if n in ("sub", "figures"):
            (out / n).mkdir()
            (out / n / "x").write_bytes(content)
        else:
            (out / n).write_bytes(content)
        os.chmod(out / n, data.draw(st.sampled_from([0o600, 0o644, 0o755]), label="file mode"))
    return (previous - edited) | other, edited


@budget(quick=6, long=300)
@given(data=st.data())
def test_a_run_touches_only_its_own_files(data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        owned, _ = _prepare(out, data)
        keep = _snapshot(out, owned | {MANIFEST})
        before = _dir_id(out)
        new = data.draw(st.sets(st.sampled_from(OUTPUTS), min_size=1), label="new set")
        taken = {n for n in new if n in {p.split("/")[0] for p in keep}}
        message = ""
        try:
            with staged_dir(out, "k") as stage:
                _write_set(stage, new, b"new")
        except ExportError as exc:
            message = str(exc)
        refused = "exists and is not a file cwstab wrote" in message
        assert refused or not message, message
        assert refused == bool(taken)
        mine = owned | {MANIFEST} | (set() if refused else new)
        assert _snapshot(out, mine) == keep  # every file cwstab does not own, byte for byte, with its mode
        assert _dir_id(out) == before
        if not refused:
            for n in new:
                got = (out / n / "a.png") if n == "figures" else (out / n)
                assert got.read_bytes().startswith(b"new")
            for n in owned - new:  # the set's stale entries are gone, the other command's stay
                assert os.path.lexists(out / n) == (n in OTHER)
        assert not list(Path(tmp).rglob(".cwstab-tx-*"))
    record("outputs_run")


WRITER = """
import sys
from pathlib import Path
from cwstab.staging import staged_dir
out, names = Path(sys.argv[1]), sys.argv[2].split(",")
print("ready", flush=True)
i = 0
while True:
    i += 1
    with staged_dir(out, "k") as st:
        for n in names:
            tag = f"gen {i}".encode()
            if n == "figures":
                (st / n).mkdir()
                (st / n / "a.png").write_bytes(tag * 50)
            else:
                (st / n).write_bytes(tag * 50)
"""


def _generations(out: Path, names: set[str]) -> set[bytes]:
    gens = set()
    for n in names:
        p = (out / n / "a.png") if n == "figures" else (out / n)
        if os.path.lexists(p):
            m = re.match(rb"gen (\d+)", p.read_bytes())
            assert m is not None, p
            gens.add(m[1])
    return gens


SIGNALS = ("SIGKILL", "SIGKILL", "SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGALRM")
"""SIGKILL cannot be waited for; every other signal is blocked while the commit renames."""


def _no_core() -> None:
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # SIGQUIT dumps no core


@budget(quick=4, long=80)
@given(data=st.data(), delay=st.floats(0.0, 0.6), signame=st.sampled_from(SIGNALS))
def test_a_run_killed_at_a_random_moment(data: st.DataObject, delay: float, signame: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        out.mkdir()
        os.chmod(out, data.draw(st.sampled_from(MODES), label="mode"))
        if os.geteuid() == 0:
            os.chown(out, *data.draw(st.sampled_from(OWNERS), label="owner"))
        foreign = data.draw(
            st.dictionaries(st.sampled_from(["notes.txt", ".hidden", "sub"]), st.binary(max_size=32), max_size=3)
        )
        for n, content in foreign.items():
            if n == "sub":
                (out / n).mkdir()
                (out / n / "x").write_bytes(content)
            else:
                (out / n).write_bytes(content)
        keep = _snapshot(out, set())
        before = _dir_id(out)
        names = data.draw(st.sets(st.sampled_from(OUTPUTS), min_size=1), label="set")
        argv = [sys.executable, "-c", WRITER, str(out), ",".join(sorted(names))]
        p = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=tmp, preexec_fn=_no_core
        )
        assert p.stdout is not None
        assert p.stdout.readline() == "ready\n"
        time.sleep(delay)
        p.send_signal(getattr(signal, signame))
        p.wait(timeout=60)
        p.stdout.close()
        assert _snapshot(out, names | {MANIFEST}) == keep  # untouched, whatever moment the kill hit
        assert _dir_id(out) == before
        if signame != "SIGKILL":  # the process ended with a complete set, with no stage left
            assert len(_generations(out, names)) <= 1
            assert not list(Path(tmp).rglob(".cwstab-tx-*"))
        sweep_stale_stages(out)  # what the next run does first: finish a killed commit, drop a killed stage
        assert len(_generations(out, names)) <= 1  # one complete set (or none yet), never a mix
        if _generations(out, names):
            assert all(os.path.lexists(out / n) for n in names)
        assert _snapshot(out, names | {MANIFEST}) == keep
        assert _dir_id(out) == before
        assert not list(Path(tmp).rglob(".cwstab-tx-*"))
    record("outputs_kill")
