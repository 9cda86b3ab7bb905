"""SIGKILL at random moments of a loop of output-set commits: what is left, and what the next run makes of it.

``python bench/bench_outputs.py [KILLS]`` (default 200, seed 19; part of ``make bench``) runs the
writer of ``tests/test_fuzz_outputs.py`` (a tight loop of :func:`cwstab.staging.staged_dir`
commits of a four-entry set into a directory that also holds a file of the user's), kills it with
SIGKILL after a uniform 0-0.6 s, and counts where the kill landed — between commits, while the
stage was written, inside the commit (a journal in the stage) — how often the directory held a
mix of two sets until the next run, and whether the next run (``sweep_stale_stages``) always
leaves one complete set with the user's file and the directory's inode unchanged
(docs/safety.md, "Outputs as a set").
"""

from __future__ import annotations

import importlib
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cwstab.staging import _journal, staged_dir, sweep_stale_stages

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

WRITER: str = vars(importlib.import_module("test_fuzz_outputs"))["WRITER"]  # the property test's writer

NAMES = ["compare.md", "fig.png", "figures", "metrics.csv"]


def _generations(out: Path) -> set[bytes]:
    gens = set()
    for n in NAMES:
        f = out / n / "a.png" if n == "figures" else out / n
        if os.path.lexists(f):
            m = re.match(rb"gen (\d+)", f.read_bytes())
            gens.add(m[1] if m else b"?")
    return gens


def main(kills: int = 200, seed: int = 19) -> dict[str, int]:
    """Run ``kills`` kills; returns the counts (also printed as JSON)."""
    rng = random.Random(seed)
    counts = {"between commits": 0, "while writing": 0, "inside the commit": 0, "mix until the next run": 0}
    counts["not one complete set after the next run"] = 0
    for _ in range(kills):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out"
            out.mkdir()
            (out / "mine.txt").write_text("mine")
            ino = os.stat(out).st_ino
            argv = [sys.executable, "-c", WRITER, str(out), ",".join(NAMES)]
            p = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True, cwd=tmp)
            assert p.stdout is not None
            p.stdout.readline()
            time.sleep(rng.uniform(0.0, 0.6))
            p.kill()
            p.wait()
            p.stdout.close()
            stages = list(Path(tmp).rglob(".cwstab-tx-*"))
            if not stages:
                counts["between commits"] += 1
            elif any(_journal(s) is not None for s in stages):
                counts["inside the commit"] += 1
            else:
                counts["while writing"] += 1
            counts["mix until the next run"] += len(_generations(out)) > 1
            sweep_stale_stages(out)
            gens = _generations(out)
            complete = len(gens) <= 1 and (not gens or all(os.path.lexists(out / n) for n in NAMES))
            complete = complete and not list(Path(tmp).rglob(".cwstab-tx-*"))
            complete = complete and (out / "mine.txt").read_text() == "mine" and os.stat(out).st_ino == ino
            counts["not one complete set after the next run"] += not complete
    print(json.dumps(counts))
    return counts


def commit_ms(rounds: int = 20) -> tuple[float, float]:
    """Median and largest wall time (ms) of the commit of a compare-sized set (4 files, 80 kB) into an existing DIR."""
    blobs = {"compare.md": 800, "compare_tiny.png": 72_000, "metrics.csv": 250, "trajectories.csv": 1_700}
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        for i in range(rounds + 1):
            cm = staged_dir(out, "compare")
            stage = cm.__enter__()
            for name, size in blobs.items():
                (stage / name).write_bytes(bytes([i % 256]) * size)
            t0 = time.perf_counter()
            cm.__exit__(None, None, None)
            times.append(1e3 * (time.perf_counter() - t0))
    rest = sorted(times[1:])  # the first commit makes DIR
    print(
        f"commit of a 4-file, 80 kB set into an existing directory: median {rest[len(rest) // 2]:.1f} ms, "
        f"max {rest[-1]:.1f} ms over {len(rest)}"
    )
    return rest[len(rest) // 2], rest[-1]


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
    commit_ms()
