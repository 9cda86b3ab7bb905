"""Wall time of the default ``cwstab compare`` and the per-step compute of each controller.

Run: ``.venv/bin/python bench/bench_compare.py`` (or ``make bench``). Target: under 20 s on the
2-core reference machine for the default comparison (5 scenarios × 3 controllers, simple plant).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cwstab.compare.run import run_compare
from cwstab.config import Settings
from cwstab.model import RollModel

TARGET_S = 20.0


def cli_wall_time(out: Path) -> float:
    """Wall time of ``cwstab compare --out OUT`` in a fresh interpreter (imports included), s."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "from cwstab.cli import main; main()", "compare", "--out", str(out)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0


def main() -> None:
    """Print the CLI wall time, the library-only time, and per-controller step statistics."""
    with tempfile.TemporaryDirectory() as tmp:
        wall = cli_wall_time(Path(tmp))
    verdict = "OK" if wall < TARGET_S else "OVER TARGET"
    print(f"cwstab compare (default, --out): {wall:.2f} s wall  [target < {TARGET_S:.0f} s: {verdict}]")

    t0 = time.perf_counter()
    result = run_compare(RollModel.nominal(), Settings())
    lib = time.perf_counter() - t0
    samples = sum(r.t.size for r in result.runs.values())
    print(f"run_compare (library, no outputs): {lib:.2f} s for {samples} controller steps")
    print(f"{'controller':<18} {'steps':>7} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} {'total s':>8}")
    for name in result.controllers:
        ns = np.concatenate([r.step_ns for (_, c), r in result.runs.items() if c == name]).astype(float)
        ms = ns / 1e6
        print(
            f"{name:<18} {ms.size:>7d} {np.median(ms):>10.4f} {np.percentile(ms, 99):>8.4f} "
            f"{ms.max():>8.3f} {ms.sum() / 1e3:>8.2f}"
        )


if __name__ == "__main__":
    main()
