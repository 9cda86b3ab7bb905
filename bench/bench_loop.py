"""Time the linear-loop verdicts: the sweep's spectral radii per controller and the design review's parts.

``python bench/bench_loop.py`` (run from a checkout; ``PYTHONPATH=<other checkout>`` times another one
with the same script, for a side-by-side before/after). Medians of the CPU time of repeated runs, one thread.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from cwstab.config import Settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.review import delay_margin, gain_margins, review_design, robustness_grid
from cwstab.model import RollModel
from cwstab.simulate.batch import PlantBatch
from cwstab.sweep.stability import linear_radius

N_PLANTS = 2000
"""Plants of the sweep's stability verdict (one chunk of the default sweep's size)."""


def _median_s(fn: Callable[[], object], repeat: int) -> float:
    """Median CPU time of this process (one thread), s: on a shared machine the wall time measures the others."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def main() -> None:
    """Print the median CPU time of each verdict (nominal wing, default settings)."""
    import cwstab

    print(f"cwstab from {cwstab.__file__}")
    s = Settings()
    model = RollModel.nominal()
    design = design_estimation_mpc(model, s)
    rng = np.random.default_rng(0)
    f = rng.uniform(0.7, 1.3, size=(4, N_PLANTS))
    plants = PlantBatch(model.J * f[0], model.K * f[1], model.B * f[2], model.delay * f[3])
    rows = []
    for name in ("pid", "pid_ff", "mpc_unconstrained"):

        def radius(n: str = name) -> object:
            return linear_radius(n, design, s, plants)

        rows.append((f"sweep radius {name} ({N_PLANTS} plants)", _median_s(radius, 7)))
    rows += [
        ("gain margins (scan + bisection)", _median_s(lambda: gain_margins(design), 7)),
        ("delay margin (scan + bisection)", _median_s(lambda: delay_margin(design), 7)),
        ("robustness grid", _median_s(lambda: robustness_grid(design), 7)),
        ("full review", _median_s(lambda: review_design(design, s), 7)),
    ]
    width = max(len(r[0]) for r in rows)
    for label, sec in rows:
        print(f"{label:<{width}}  {sec * 1e3:9.1f} ms CPU")


if __name__ == "__main__":
    with threadpool_limits(limits=1):
        main()
