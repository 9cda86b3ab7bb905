"""The default ``cwstab compare`` serial (``--workers 1``) and on its process pool, side by side.

Run: ``.venv/bin/python bench/bench_compare_parallel.py [REPEATS]`` (or ``make bench``). Each repeat
runs the serial command, then the parallel one, in fresh interpreters (imports included), and prints
the wall and CPU time of each, the 1-minute load average around it (the machine is shared: other
jobs' load inflates the wall times) and the ratio parallel / serial. Targets (issue 20, item 7):
parallel ≤ 20 s wall and ≤ 0.6 × serial on the 2-core reference machine. The printed metrics of
both runs must agree (the per-step wall-time columns aside; the byte-level check of metrics.csv
and trajectories.csv is ``tests/test_compare_parallel.py``).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass

TARGET_S = 20.0
TARGET_RATIO = 0.6
TIME_COLUMNS = (9, 10)
"""Columns of the printed table that are measured step times (ms med, ms p99), not results."""


@dataclass(frozen=True)
class Timing:
    """One CLI run: wall and CPU (user + system, the workers included) time, s; load before and after."""

    wall: float
    cpu: float
    load: tuple[float, float]
    rows: tuple[tuple[str, ...], ...]


def run_cli(*args: str) -> Timing:
    """Run ``cwstab compare ARGS`` in a fresh interpreter; its time and the table rows it printed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", "from cwstab.cli import main; main()", "compare", *args],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rows = []
    for line in out.splitlines():
        if line.startswith("│"):
            cells = [c.strip() for c in line.strip("│").split("│")]
            rows.append(tuple("" if i in TIME_COLUMNS else c for i, c in enumerate(cells)))
    return Timing(wall, cpu, (load0, os.getloadavg()[0]), tuple(rows))


def main(repeats: int = 1) -> int:
    """Print serial and parallel timings per repeat and the verdict on the last pair; 1 if the tables differ."""
    print(f"CPUs usable: {len(os.sched_getaffinity(0))}; cwstab compare (default: 7 scenarios × 4 controllers)")
    print(f"{'run':<10} {'wall s':>7} {'cpu s':>7} {'load 1-min before→after':>24}")
    ratio, par = float("nan"), float("nan")
    for _ in range(repeats):
        s = run_cli("--workers", "1")
        p = run_cli()
        for name, t in (("serial", s), ("parallel", p)):
            print(f"{name:<10} {t.wall:>7.2f} {t.cpu:>7.2f} {t.load[0]:>13.2f} → {t.load[1]:.2f}")
        if s.rows != p.rows or not s.rows:
            print("the serial and parallel metrics differ", file=sys.stderr)
            return 1
        ratio, par = p.wall / s.wall, p.wall
        print(f"parallel / serial: {ratio:.2f}; metrics identical ({len(s.rows)} rows)")
    ok = par <= TARGET_S and ratio <= TARGET_RATIO
    verdict = "OK" if ok else "OVER TARGET (see the load: other jobs share the cores)"
    print(f"target ≤ {TARGET_S:.0f} s and ≤ {TARGET_RATIO} × serial: {verdict}")
    return 0


if __name__ == "__main__":
    n = sys.argv[1] if len(sys.argv) > 1 else ""  # under bench/run_all.py argv holds bench names
    raise SystemExit(main(int(n) if n.isdigit() else 1))
