"""Time the linear-loop verdicts: the sweep's spectral radii per controller and the design review's parts.

``python bench/bench_loop.py`` (run from a checkout; ``PYTHONPATH=<other checkout>`` times another one
with the same script, for a side-by-side before/after). The least CPU time of 15 runs each, one thread.
"""

from __future__ import annotations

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


def _best_s(fn: Callable[[], object], repeat: int) -> float:
    """Least CPU time of this process (one thread) over ``repeat`` runs, s.

    On a shared machine the wall time measures the other processes and even the CPU time is inflated by
    their cache and core contention; the least of many runs is the least disturbed one (as ``timeit`` advises).
    """
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def main() -> None:
    """Print the least CPU time of each verdict (nominal wing, default settings)."""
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

        rows.append((f"sweep radius {name} ({N_PLANTS} plants)", _best_s(radius, 15)))
    rows += [
        ("gain margins (scan + bisection)", _best_s(lambda: gain_margins(design), 15)),
        ("delay margin (scan + bisection)", _best_s(lambda: delay_margin(design), 15)),
        ("robustness grid", _best_s(lambda: robustness_grid(design), 15)),
        ("full review", _best_s(lambda: review_design(design, s), 15)),
    ]
    width = max(len(r[0]) for r in rows)
    for label, sec in rows:
        print(f"{label:<{width}}  {sec * 1e3:9.1f} ms CPU")


if __name__ == "__main__":
    with threadpool_limits(limits=1):
        main()
