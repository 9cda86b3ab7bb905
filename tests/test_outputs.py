"""Outputs as a set: a staged directory swapped in with one rename, cleaned on signals, swept when stale."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cwstab.errors import ExportError
from cwstab.fileio import check_output_path, staged_dir, sweep_stale_stages

BIN = Path(sys.executable).parent / "cwstab"
SHORT = (
    "[scenarios.short]\nkind = 'weight_steps'\nduration_s = 5.0\ntimes_s = [1.0]\nweights_lb = [15.0]\n"
    "[scenarios.short.sensor]\nspikes = { times_s = [2.0], values_rad = [nan] }\n"
)
FILES = ["compare.md", "compare_short.png", "metrics.csv", "trajectories.csv"]


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_swap_keeps_what_is_not_replaced_and_leaves_no_sibling(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with staged_dir(out) as stage:  # a.txt is cwstab's (in the manifest); keep.txt and sub/ are not
        (stage / "a.txt").write_text("old a")
    (out / "sub").mkdir(parents=True)
    (out / "keep.txt").write_text("keep")
    (out / "sub" / "x").write_text("x")
    with staged_dir(out) as stage:
        assert stage.parent == out  # inside the existing directory: its group, ACL and device
        (stage / "a.txt").write_text("new a")
    assert (out / "a.txt").read_text() == "new a"
    assert (out / "keep.txt").read_text() == "keep"
    assert (out / "sub" / "x").read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_failure_leaves_the_old_set_and_no_stage(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old")

    def fail_half_way() -> None:
        with staged_dir(out) as stage:
            (stage / "a.txt").write_text("half")
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert (out / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_stale_stages_of_dead_processes_are_swept(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    dead = _dead_pid()
    stale = tmp_path / f".out.stage-{dead}-abcd"
    stale.mkdir()
    (stale / "metrics.csv").write_text("partial")
    live = tmp_path / f".out.stage-{os.getppid()}-abcd"  # a live process's stage is not touched
    live.mkdir()
    legacy = out / ".cwstab-stage-xyz"
    legacy.mkdir()
    with staged_dir(out) as stage:
        (stage / "m").write_text("1")
    assert not stale.exists()
    assert not legacy.exists()
    assert live.exists()


def test_old_set_is_restored_when_a_crash_lost_the_directory(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old = tmp_path / f".out.old-{_dead_pid()}-0123"
    old.mkdir()
    (old / "a.txt").write_text("complete old")
    sweep_stale_stages(out)
    assert (out / "a.txt").read_text() == "complete old"
    assert not old.exists()


def test_output_path_checks(tmp_path: Path) -> None:
    log = tmp_path / "x.csv"
    log.write_text("t\n")
    with pytest.raises(ExportError, match=r"--out is also an input"):
        check_output_path("--out", log, [log], directory=False)
    with pytest.raises(ExportError, match=r"--out must be a file name \(it is an existing directory\)"):
        check_output_path("--out", tmp_path, [log], directory=False)
    with pytest.raises(ExportError, match=r"--out must be a directory"):
        check_output_path("--out", log, [], directory=True)
    assert check_output_path("--out", tmp_path / "m.toml", [log, None], directory=False) == tmp_path / "m.toml"


def test_sigterm_while_staging_removes_the_stage(tmp_path: Path) -> None:
    """Issue 8: SIGTERM during staging left `.cwstab-stage-*` with partial files every time."""
    out = tmp_path / "out"
    code = (
        "import os, signal, time\n"
        "from cwstab.fileio import staged_dir\n"
        f"with staged_dir({str(out)!r}) as st:\n"
        "    (st / 'half.txt').write_text('x')\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    time.sleep(5)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], timeout=60)
    assert p.returncode == -signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


def _complete(d: Path, ref: Path) -> bool:
    """``d`` holds exactly a complete compare set (the trajectories as the reference run's)."""
    if sorted(p.name for p in d.iterdir()) != [".cwstab-manifest.json", *FILES]:
        return False
    png = (d / "compare_short.png").read_bytes()
    metrics = (d / "metrics.csv").read_text().splitlines()
    return (
        png.startswith(b"\x89PNG")
        and png.endswith(b"IEND\xaeB`\x82")
        and len(metrics) == 2
        and metrics[0] == (ref / "metrics.csv").read_text().splitlines()[0]
        and (d / "trajectories.csv").read_bytes() == (ref / "trajectories.csv").read_bytes()
        and (d / "compare.md").read_text().rstrip().endswith("(compare_short.png)")
    )


@pytest.mark.slow
def test_sigterm_at_random_points_of_compare_leaves_a_complete_set(tmp_path: Path) -> None:
    """Kill `cwstab compare --out DIR` with SIGTERM 8 times: DIR is always the complete old or new set.

    4 concurrent lanes x 2 rounds, each kill at a random point of 0.5-1.05 of a run's wall time (staging,
    the swap, the old set's removal); 20 kills (5 rounds) was the same check at 7 instead of 4 runs per lane."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(SHORT)
    ref = tmp_path / "ref"

    def argv(out: Path) -> list[str]:
        return [
            str(BIN),
            "compare",
            "--config",
            str(cfg),
            "--scenario",
            "short",
            "--controller",
            "pid",
            "--out",
            str(out),
        ]

    rng = random.Random(20261215)
    lanes = [tmp_path / f"lane{i}" for i in range(4)]
    for lane in lanes:
        lane.mkdir()
    # the old sets, made by 4 concurrent runs: their wall time calibrates the kill points; the first lane's
    # (a copy) is the reference every other set must equal (a run of its own was one more cwstab start, 1.9 s CPU)
    t0 = time.monotonic()
    first = [subprocess.Popen(argv(lane / "out"), stdout=subprocess.DEVNULL) for lane in lanes]
    assert all(p.wait(timeout=300) == 0 for p in first)
    full = time.monotonic() - t0
    shutil.copytree(lanes[0] / "out", ref)
    assert _complete(ref, ref)
    assert all(_complete(lane / "out", ref) for lane in lanes)
    outcomes = {"old": 0, "new": 0}
    for _round in range(2):  # 4 lanes x 2 rounds = 8 kills
        procs = []
        for lane in lanes:
            old_metrics = (lane / "out" / "metrics.csv").read_bytes()
            procs.append((lane, old_metrics, subprocess.Popen(argv(lane / "out"), stdout=subprocess.DEVNULL)))
        delays = sorted((rng.uniform(0.5, 1.05) * full, i) for i in range(len(procs)))
        start = time.monotonic()
        for delay, i in delays:
            time.sleep(max(0.0, start + delay - time.monotonic()))
            procs[i][2].send_signal(signal.SIGTERM)
        for lane, old_metrics, p in procs:
            p.wait(timeout=120)
            out = lane / "out"
            assert _complete(out, ref), sorted(x.name for x in out.iterdir())
            assert sorted(x.name for x in lane.iterdir()) == ["out"]  # no stage, no old set left
            outcomes["old" if (out / "metrics.csv").read_bytes() == old_metrics else "new"] += 1
    assert sum(outcomes.values()) == 8
    print(f"SIGTERM outcomes over 8 kills: {outcomes}")
