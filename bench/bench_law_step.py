"""Per-step Python cost of each controller and of the sensor gate: the single-run objects and the batched at N = 1.

Run: ``.venv/bin/python bench/bench_law_step.py`` (``cd /tmp && PYTHONPATH=DIR python -P REPO/bench/...``
measures another tree's ``cwstab/``). Each object steps through the same 2 000 readings (a decaying
oscillation of 0.1 rad with 0.1° noise, the gate's and the laws' ordinary path; every 200th reading NaN so the
rejection path is in the mix), open loop; the figure is µs per step, the least of ``--rounds`` runs of 2 000
steps (process CPU time, one BLAS thread). Default settings, the constrained MPC on DAQP. Issue 18 item 2:
whether a single run can be the batched law at N = 1, and what the one implementation costs per step.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from cwstab.config import Settings
from cwstab.controllers.batch_gate import BatchGate
from cwstab.controllers.context import BuildContext
from cwstab.controllers.registry import CONTROLLERS
from cwstab.model import RollModel
from cwstab.safety import SensorGate

STEPS = 2000


def readings() -> list[float]:
    """The 2 000 readings (rad) every object steps through."""
    rng = np.random.default_rng(1)
    k = np.arange(STEPS)
    y = 0.1 * np.exp(-k / 600.0) * np.cos(k / 15.0) + np.deg2rad(0.1) * rng.standard_normal(STEPS)
    y[::200] = np.nan
    return [float(v) for v in y]


def per_step_us(fn: Callable[[float], object], reset: Callable[[], None], ys: list[float], rounds: int) -> float:
    """Least CPU time per call of ``fn`` over ``ys``, µs."""
    best = float("inf")
    for _ in range(rounds):
        reset()
        t0 = time.process_time_ns()
        for y in ys:
            fn(y)
        best = min(best, time.process_time_ns() - t0)
    return best / len(ys) / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--single", action="store_true", help="the single-run objects only (no batched N = 1)")
    args = ap.parse_args()
    base = Settings()
    s = dataclasses.replace(base, mpc=dataclasses.replace(base.mpc, qp_backend="daqp"))
    ctx = BuildContext(RollModel.nominal(), s)
    ys = readings()
    rows: list[tuple[str, float]] = []
    for spec in CONTROLLERS:
        name = spec.name
        c = spec.build(ctx)
        rows.append((f"{name}: Controller.step (single run)", per_step_us(c.step, c.reset, ys, args.rounds)))
        if spec.batch is None or args.single:
            continue
        b = spec.batch(ctx, 1)
        arr = [np.array([y]) for y in ys]
        it: list[int] = [0]

        def bstep(_: float, b: object = b, arr: list[np.ndarray] = arr, it: list[int] = it) -> object:
            i = it[0] % STEPS
            it[0] += 1
            return b.step(arr[i])  # type: ignore[attr-defined]

        rows.append((f"{name}: batched step, N = 1", per_step_us(bstep, b.reset, ys, args.rounds)))
    gp = ctx.design.gate
    g = SensorGate(gp)

    def gstep(y: float) -> float:
        g.accept(y, 0.0)
        return g.guard(10.0 * y)

    rows.append(("gate: accept + guard (single run)", per_step_us(gstep, g.reset, ys, args.rounds)))
    if args.single:
        for label, us in rows:
            print(f"{label:50s} {us:8.2f} µs/step")
        return
    bg = BatchGate(gp, 1)
    zero = np.zeros(1)

    def bgstep(y: float) -> object:
        a = np.array([y])
        bg.accept(a, zero)
        return bg.guard(10.0 * a)

    rows.append(("gate: batched accept + guard, N = 1", per_step_us(bgstep, bg.reset, ys, args.rounds)))
    for label, us in rows:
        print(f"{label:50s} {us:8.2f} µs/step")


if __name__ == "__main__":
    with threadpool_limits(1):
        main()
