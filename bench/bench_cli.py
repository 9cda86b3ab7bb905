"""The CLI's start-up (``make bench``): ``cwstab --help``, ``cwstab <cmd> --help`` and ``cwstab --version``
wall times next to ``python -c "import typer"`` on the same machine, median of 3 runs each.

Issue 20's target: every help within 0.5 s of the typer import. The runs alternate (typer, then each
command line) so a change of machine load hits all of them alike; the load average is printed with them.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import time

RUNS = 3
TARGET_S = 0.5
"""A help may take at most this much longer than ``import typer``, s."""
COMMANDS: tuple[tuple[str, ...], ...] = (
    ("--help",),
    ("--version",),
    ("compare", "--help"),
    ("sweep", "--help"),
    ("design", "--help"),
    ("identify", "--help"),
    ("limit", "--help"),
)
CLI = "import sys; from cwstab.cli import main; sys.argv[0] = 'cwstab'; main(sys.argv[1:])"
"""What the console script runs (``cwstab = cwstab.cli:main``), without relying on the venv's bin/ on PATH."""


def wall(argv: list[str]) -> float:
    """Wall time of one run of ``argv``, s (output discarded); NaN when it exits non-zero."""
    t0 = time.perf_counter()
    res = subprocess.run(argv, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0 if res.returncode == 0 else float("nan")


def main() -> int:
    """Print the medians; exit 1 when a help misses the target or fails."""
    runs: dict[str, list[float]] = {"import typer": []}
    for _ in range(RUNS):
        runs["import typer"].append(wall([sys.executable, "-c", "import typer"]))
        for cmd in COMMANDS:
            runs.setdefault("cwstab " + " ".join(cmd), []).append(wall([sys.executable, "-c", CLI, *cmd]))
    base = statistics.median(runs["import typer"])
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"median of {RUNS} runs, {os.cpu_count()} CPUs, load average {load:.2f}")
    print(f"{'command':<26} {'median s':>9} {'- typer s':>10}")
    failed = []
    for name, times in runs.items():
        if any(math.isnan(t) for t in times):
            print(f"{name:<26} {'failed':>9}")
            failed.append(f"{name} (exit != 0)")
            continue
        med = statistics.median(times)
        print(f"{name:<26} {med:>9.3f} {med - base:>10.3f}")
        if name != "import typer" and med - base > TARGET_S:
            failed.append(name)
    if failed:
        print(f"over the {TARGET_S} s target: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
