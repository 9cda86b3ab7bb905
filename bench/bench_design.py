"""Time ``cwstab design`` and the parts of its review (``make bench``, or ``python bench/bench_design.py``)."""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import delay_margin, gain_margins, review_design, robustness_grid
from cwstab.model import RollModel
from cwstab.steps.design import design_step


def _median_s(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    """Print the median wall time of each stage (nominal wing, default settings)."""
    settings = Settings()
    model = RollModel.nominal()
    design = design_estimation_mpc(model, settings)
    grid = robustness_grid(design)
    n = grid.radius.size
    rows = [
        ("design (observer + MPC + QP data)", _median_s(lambda: design_estimation_mpc(model, settings), 10)),
        ("gain margins (scan + bisection)", _median_s(lambda: gain_margins(design), 5)),
        ("delay margin (scan + bisection)", _median_s(lambda: delay_margin(design), 5)),
        (f"robustness grid ({n} plants)", _median_s(lambda: robustness_grid(design), 5)),
        ("full review", _median_s(lambda: review_design(design, settings), 5)),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        rows.append(
            ("design_step (in-process, all files)", _median_s(lambda: design_step(None, None, None, Path(tmp)), 5))
        )
        exe = Path(sys.executable).with_name("cwstab")
        cmd = [str(exe), "design", "--out", tmp]
        rows.append(
            (
                "`cwstab design` (new process)",
                _median_s(lambda: subprocess.run(cmd, check=True, capture_output=True), 3),
            )
        )
    width = max(len(r[0]) for r in rows)
    for name, sec in rows:
        print(f"{name:<{width}}  {sec * 1e3:9.1f} ms")
    grid_s = rows[3][1]
    print(f"robustness grid: {n / grid_s:,.0f} plants/s (J x K x B x Td grid {grid.radius.shape})")


if __name__ == "__main__":
    main()
