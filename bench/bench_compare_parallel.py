"""The default ``cwstab compare`` serial (``--workers 1``) and on its process pool, side by side.

Run: ``.venv/bin/python bench/bench_compare_parallel.py [REPEATS]`` (or ``make bench``). Each repeat
runs the serial command, then the parallel one, in fresh interpreters (imports included), and prints
the wall and CPU time of each, the 1-minute load average around it (the machine is shared: other
jobs' load inflates the wall times) and the ratio parallel / serial. Targets (issue 20, item 7):
parallel ≤ 20 s wall and ≤ 0.6 × serial on the 2-core reference machine. The printed metrics of
both runs must agree (the per-step wall-time columns aside; the byte-level check of metrics.csv
and trajectories.csv is ``tests/test_compare_parallel.py``).

The cores are shared (8 jobs, each its own scheduler autogroup), and under load a job's processes
share one autogroup's slice: the wall times then show little of the pool. The *critical-path CPU*
(the parent's CPU time plus the busiest worker's, read from /proc during the run) is what the wall
time would be on otherwise idle cores; it is printed next to the wall time.
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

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
    worker_cpu: tuple[float, ...] = ()
    """CPU time of each pool worker, s (read from /proc while the run goes on)."""

    @property
    def critical_cpu(self) -> float:
        """The parent's CPU plus the busiest worker's: the wall time on otherwise idle cores, s."""
        return self.cpu - sum(self.worker_cpu) + max(self.worker_cpu, default=0.0)


def run_cli(*args: str) -> Timing:
    """Run ``cwstab compare ARGS`` in a fresh interpreter; its time and the table rows it printed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    cmd = [sys.executable, "-c", "from cwstab.cli import main; main()", "compare", *args]
    workers: dict[int, float] = {}
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as proc:
        while proc.poll() is None:  # sample the workers' CPU time until the end
            for pid in _children(proc.pid):
                workers[pid] = max(workers.get(pid, 0.0), _cpu_seconds(pid))
            time.sleep(0.05)
        out = proc.stdout.read() if proc.stdout else ""
    if proc.returncode != 0:
        raise SystemExit(f"cwstab compare {' '.join(args)}: exit {proc.returncode}")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rows = []
    for line in out.splitlines():
        if line.startswith("│"):
            cells = [c.strip() for c in line.strip("│").split("│")]
            rows.append(tuple("" if i in TIME_COLUMNS else c for i, c in enumerate(cells)))
    return Timing(wall, cpu, (load0, os.getloadavg()[0]), tuple(rows), tuple(workers.values()))


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _cpu_seconds(pid: int) -> float:
    """utime + stime of ``pid`` from /proc/<pid>/stat, s (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(repeats: int = 1) -> int:
    """Print serial and parallel timings per repeat and the verdict on the last pair; 1 if the tables differ."""
    print(f"CPUs usable: {len(os.sched_getaffinity(0))}; cwstab compare (default: 7 scenarios × 4 controllers)")
    print(f"{'run':<10} {'wall s':>7} {'cpu s':>7} {'critical-path cpu s':>20} {'load 1-min before→after':>24}")
    ratio, par = float("nan"), float("nan")
    for _ in range(repeats):
        s = run_cli("--workers", "1")
        p = run_cli()
        for name, t in (("serial", s), ("parallel", p)):
            crit = t.critical_cpu
            print(f"{name:<10} {t.wall:>7.2f} {t.cpu:>7.2f} {crit:>20.2f} {t.load[0]:>13.2f} → {t.load[1]:.2f}")
        if s.rows != p.rows or not s.rows:
            print("the serial and parallel metrics differ", file=sys.stderr)
            return 1
        ratio, par = p.wall / s.wall, p.wall
        workers = ", ".join(f"{c:.1f}" for c in p.worker_cpu)
        print(
            f"parallel / serial: wall {ratio:.2f}, critical-path CPU {p.critical_cpu / s.critical_cpu:.2f} "
            f"(worker CPU s: {workers}); metrics identical ({len(s.rows)} rows)"
        )
    ok = par <= TARGET_S and ratio <= TARGET_RATIO
    verdict = "OK" if ok else "OVER TARGET (see the load: other jobs share the cores)"
    print(f"target ≤ {TARGET_S:.0f} s and ≤ {TARGET_RATIO} × serial: {verdict}")
    return 0


if __name__ == "__main__":
    n = sys.argv[1] if len(sys.argv) > 1 else ""  # under bench/run_all.py argv holds bench names
    raise SystemExit(main(int(n) if n.isdigit() else 1))
