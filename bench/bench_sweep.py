"""Throughput of the batched engine against today's per-run loop, measured in the same run; instability rates.

Run: ``.venv/bin/python bench/bench_sweep.py`` (or ``make bench``). Targets (issue 11, on the 2-core machine):
PID and unconstrained MPC ≥ 2 M closed-loop steps/s and ≥ 30× the per-run loop; constrained MPC (DAQP)
≥ 50 k steps/s; 10 000 samples × 600 steps of the unconstrained MPC in < 5 s. Every engine figure includes
the disturbance and noise preparation and the metrics, BLAS limited to one thread (threadpoolctl), as in a
sweep's worker. Then, on the identified model (``build/model.toml``, made by ``cwstab identify`` on the
bundled logs if missing) with its covariance: the instability rate of each controller over 10 000 samples
with its Wilson 95 % interval.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from cwstab.artifacts.model_toml import read_model_toml
from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.design.bundle import design_estimation_mpc
from cwstab.metrics_batch import batch_metrics
from cwstab.model import RollModel
from cwstab.simulate.batch import PlantBatch, run_batch
from cwstab.simulate.closed_loop import simulate
from cwstab.simulate.plant import ImuNoise, SimplePlant
from cwstab.simulate.scenarios import select_scenarios
from cwstab.sweep.ensemble import build_ensemble, read_covariance
from cwstab.sweep.run import SweepSpec, run_sweep, wilson
from cwstab.sweep.spec import with_sweep
from cwstab.sweep.stability import linear_radius

SETTINGS = dataclasses.replace(Settings(), mpc=dataclasses.replace(Settings().mpc, qp_backend="daqp"))
NOMINAL = RollModel.nominal()
SCENARIO = dataclasses.replace(select_scenarios(SETTINGS, ["step_30lb"])[0], duration_s=59.9)  # 600 steps


def _plants(n: int, seed: int = 1) -> PlantBatch:
    rng = np.random.default_rng(seed)
    return PlantBatch(
        NOMINAL.J * rng.uniform(0.9, 1.1, n),
        NOMINAL.K * rng.uniform(0.9, 1.1, n),
        NOMINAL.B * rng.uniform(0.9, 1.1, n),
        rng.uniform(0.9, 1.1, n),
    )


def per_run_rate(name: str, runs: int) -> tuple[float, float]:
    """Closed-loop steps/s of today's loop (simulate + compute_metrics, one run after another): wall, CPU."""
    from cwstab.metrics import compute_metrics

    ctrl = build_controllers(NOMINAL, SETTINGS, [name])[name]
    plants = _plants(runs)
    t0, c0 = time.perf_counter(), time.process_time()
    steps = 0
    for i in range(runs):
        plant = SimplePlant(plants.model(i), 0.1, 800.0, ImuNoise(np.deg2rad(0.1), i), 20)
        res = simulate(ctrl, plant, SCENARIO, SETTINGS)
        compute_metrics(res)
        steps += res.t.size
    return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0)


def batch_rate(name: str, n: int) -> tuple[float, float, int]:
    """Closed-loop steps/s of the batched engine on ``n`` plants (wall, CPU) and the QP solves it needed."""
    plants = _plants(n)
    design = design_estimation_mpc(NOMINAL, SETTINGS)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_batch(name, NOMINAL, SETTINGS, plants, SCENARIO, np.arange(n), design=design)
    batch_metrics(res)
    steps = n * res.t.size
    return steps / (time.perf_counter() - t0), steps / (time.process_time() - c0), res.qp_solves


def _two_workers() -> Any:
    """A local Dask cluster of two single-threaded worker processes on 127.0.0.1 (no dashboard port taken)."""
    import logging

    from distributed import LocalCluster

    return LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        silence_logs=logging.ERROR,
    )


def big_spec() -> SweepSpec:
    """10 000 samples × 600 steps of the unconstrained MPC (chunks of 2 500)."""
    s = with_sweep(SETTINGS, samples=10_000, chunk_size=2500, source="nominal")
    ens = build_ensemble(NOMINAL, with_sweep(s, J="uniform(5700, 7000)", Td="uniform(0.9, 1.1)").sweep)
    return SweepSpec(NOMINAL, s, (SCENARIO,), ("mpc_unconstrained",), ens)


def big_sweeps() -> None:
    """Wall time of the 10 000-sample sweep in this process and on a local 2-process Dask cluster."""
    spec = big_spec()
    c0 = time.process_time()
    run = run_sweep(spec, workers=1)
    cpu = time.process_time() - c0
    verdict = "OK" if run.seconds < 5 else "MISSED"
    print(
        f"10 000 samples x 600 steps, unconstrained MPC, this process: {run.seconds:.2f} s wall, {cpu:.2f} s CPU "
        f"({run.steps / run.seconds:,.0f} steps/s) [target < 5 s: {verdict}]"
    )
    t0 = time.perf_counter()
    with _two_workers() as cluster:
        start = time.perf_counter() - t0
        for label in ("cold workers (imports included)", "warm workers"):
            run = run_sweep(spec, scheduler=cluster.scheduler_address)
            print(
                f"  same on 2 local Dask workers, {label}: {run.seconds:.2f} s ({run.steps / run.seconds:,.0f} "
                f"steps/s; cluster start {start:.1f} s not included)"
            )


CHUNK_SIZES = (250, 500, 1000, 2500, 5000, 10_000)
"""The ``[sweep] chunk_size`` values :func:`chunk_scan` measures."""


def chunk_scan(samples: int = 10_000) -> None:
    """Steps/s of the unconstrained-MPC sweep over :data:`CHUNK_SIZES`: this process, then 2 local Dask workers.

    The same 10 000 samples × 600 steps as :func:`big_sweeps`; in this process the rate per CPU second
    is printed too (the rate a core of its own gives, little affected by other jobs' load); on Dask the
    workers are warmed by one run first. With 2 workers a chunk of all the samples runs on one of them.
    """
    import os

    def spec(size: int) -> SweepSpec:
        base = big_spec()
        return dataclasses.replace(base, settings=with_sweep(base.settings, chunk_size=size, samples=samples))

    print(f"chunk_size scan, {samples} samples x 600 steps, unconstrained MPC (load {os.getloadavg()[0]:.1f}):")
    print(f"{'chunk_size':>10} {'1 process wall':>16} {'(per CPU s)':>14} {'2 Dask workers':>16}")
    local: dict[int, tuple[float, float]] = {}
    for size in CHUNK_SIZES:
        c0 = time.process_time()
        run = run_sweep(spec(size), workers=1)
        local[size] = (run.steps / run.seconds, run.steps / (time.process_time() - c0))
    with _two_workers() as cluster:
        run_sweep(spec(CHUNK_SIZES[0]), scheduler=cluster.scheduler_address)  # warm the workers
        for size in CHUNK_SIZES:
            run = run_sweep(spec(size), scheduler=cluster.scheduler_address)
            wall, cpu = local[size]
            print(f"{size:>10} {wall:>16,.0f} {cpu:>14,.0f} {run.steps / run.seconds:>16,.0f}")
    print(f"  (load after: {os.getloadavg()[0]:.1f}; default [sweep] chunk_size = {Settings().sweep.chunk_size})")


def identified_model() -> Path:
    """``build/model.toml``, identified from the bundled logs if missing."""
    path = Path("build/model.toml")
    if path.exists():
        return path
    tmp = Path(tempfile.mkdtemp()) / "model.toml"
    data = Path("data")
    fits = [str(p) for p in sorted(data.glob("*.csv")) if not p.name.startswith("validation")]
    subprocess.run(
        [sys.executable, "-m", "cwstab.cli", "identify", *fits, "--out", str(tmp)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return tmp


def main() -> None:
    """Print the throughput table, the 10 000-sample time and the instability rates."""
    import os

    load = os.getloadavg()
    if "chunks" in sys.argv[1:]:  # bench/bench_sweep.py chunks: the chunk_size scan only
        chunk_scan()
        return
    print(f"machine: {len(os.sched_getaffinity(0))} CPUs, load average {load[0]:.1f} (other processes share them)")
    with threadpool_limits(limits=1):
        print("closed-loop steps/s, wall (and per CPU second of this process, the rate a core of its own gives):")
        print(f"{'controller':<18} {'per-run loop':>22} {'batched':>26} {'ratio':>6}  target")
        for name, n, target in (("pid", 2000, 2e6), ("mpc_unconstrained", 2000, 2e6), ("mpc_constrained", 500, 5e4)):
            base, base_cpu = per_run_rate(name, 6 if name != "mpc_constrained" else 3)
            rate, rate_cpu, qp = batch_rate(name, n)
            ok = rate >= target and (name == "mpc_constrained" or rate >= 30 * base)
            extra = f"  (DAQP solves on {100 * qp / (n * 600):.2f} % of the steps)" if name == "mpc_constrained" else ""
            tgt = f">= {target:.0e}" + (" and >= 30x" if name != "mpc_constrained" else "")
            print(
                f"{name:<18} {base:>10,.0f} ({base_cpu:>9,.0f}) {rate:>12,.0f} ({rate_cpu:>11,.0f}) "
                f"{rate / base:>5.0f}x  {tgt}: {'OK' if ok else 'MISSED'}{extra}"
            )
    big_sweeps()
    chunk_scan()
    path = identified_model()
    model = read_model_toml(path)
    cov = read_covariance(path)
    s = with_sweep(SETTINGS, samples=10_000, seed=0)
    ens = build_ensemble(model, s.sweep, cov)
    design = design_estimation_mpc(model, s)
    origin = cov.origin if cov is not None else "none"
    print(f"instability over {ens.n} plants from {path} ({origin}: {ens.source}):")
    for name in ("pid", "pid_ff", "mpc_unconstrained", "mpc_constrained"):
        r = linear_radius(name, design, s, ens.plants())
        k = int(np.sum(r >= 1.0))
        lo, hi = wilson(k, ens.n)
        print(
            f"  {name:<18} unstable {k}/{ens.n} = {100 * k / ens.n:.2f} % [95 % CI {100 * lo:.3f}, {100 * hi:.3f} %], "
            f"largest spectral radius {r.max():.5f}"
        )


if __name__ == "__main__":
    main()
