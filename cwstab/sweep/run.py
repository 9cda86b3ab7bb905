"""Run a sweep: the ensemble cut into chunks, each chunk simulated by the batched engine, locally or on Dask.

A chunk is a contiguous range of samples; it runs every scenario × controller of the sweep on its samples
and returns one column array per output column. Chunks are fixed by ``[sweep] chunk_size`` alone and every
sample carries its own seeds, so the result is the same whatever the number of workers, and whichever worker
(re)runs a chunk: a killed worker costs only its chunk, which Dask reschedules. The rows are assembled in one
canonical order (scenario, controller, sample), never in completion order.

Execution: ``workers = 1`` runs the chunks in this process; otherwise a ``dask.distributed.LocalCluster`` of
single-threaded worker processes on 127.0.0.1, or the cluster at ``scheduler`` (``tcp://host:port``). In every
worker the chunk runs under ``threadpoolctl.threadpool_limits(1)`` (the engine is element-wise; more BLAS
threads only compete for the cores), and the chunk reports the BLAS thread count it saw.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import ConfigError, CwstabError
from cwstab.metrics import METRIC_COLUMNS, compute_metrics
from cwstab.metrics_batch import EXTRA_COLUMNS, batch_metrics
from cwstab.model import RollModel
from cwstab.simulate.batch import BatchTorqueFn, run_batch
from cwstab.simulate.scenarios import Scenario
from cwstab.simulate.turbulence import BatchTurbulence, Turbulence
from cwstab.sweep.ensemble import Ensemble
from cwstab.sweep.stability import linear_radius

ProgressFn = Callable[[int, int], None]
"""Called with (closed-loop steps done so far, total steps)."""
OUT_METRICS = (*METRIC_COLUMNS, *(c for c in EXTRA_COLUMNS if c not in METRIC_COLUMNS))
"""The metric columns of a sweep row."""


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """Everything a chunk needs (sent once to every worker).

    Attributes
    ----------
    model : RollModel
        The design model of the controllers (the same for every sample).
    settings : Settings
        All settings (τmax, noise σ, controllers' settings, substeps, motors).
    scenarios : tuple of Scenario
        In output order.
    controllers : tuple of str
        In output order.
    ensemble : Ensemble
        The samples.
    plant : str
        ``"simple"`` (batched) or ``"motors"`` (a per-sample loop on MotorPlant).
    """

    model: RollModel
    settings: Settings
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...]
    ensemble: Ensemble
    plant: str = "simple"

    def steps(self, n_samples: int) -> int:
        """Closed-loop steps of ``n_samples`` samples."""
        Ts = self.settings.mpc.Ts
        per = sum(round(sc.duration_s / Ts) + 1 for sc in self.scenarios) * len(self.controllers)
        return per * n_samples


def plan_chunks(n: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of at most ``chunk_size`` samples covering ``range(n)``."""
    return [(a, min(a + chunk_size, n)) for a in range(0, n, chunk_size)]


_DESIGNS: dict[tuple[object, str], EstimationMPCDesign] = {}


def _design(model: RollModel, settings: Settings) -> EstimationMPCDesign:
    key = (model, settings.digest())
    if key not in _DESIGNS:
        _DESIGNS.clear()
        _DESIGNS[key] = design_estimation_mpc(model, settings)
    return _DESIGNS[key]


def _run_settings(settings: Settings) -> Settings:
    """The sweep runs the constrained MPC through DAQP (the fast path)."""
    return dataclasses.replace(settings, mpc=dataclasses.replace(settings.mpc, qp_backend="daqp"))


def _tau_w(spec: SweepSpec, sc: Scenario, seeds: np.ndarray) -> BatchTorqueFn | None:
    if isinstance(sc.disturbance, Turbulence):
        return BatchTurbulence(sc.disturbance, seeds.tolist(), spec.settings, sc.duration_s + 2 * spec.settings.mpc.Ts)
    return None


def run_chunk(spec: SweepSpec, start: int, stop: int) -> dict[str, Any]:
    """Simulate samples ``[start, stop)`` on every scenario × controller; columns + ``_meta``."""
    t0 = time.perf_counter()
    with threadpool_limits(limits=1):
        blas = max((int(p.get("num_threads", 1)) for p in threadpool_info()), default=1)
        cols = _simulate_chunk(spec, start, stop)
    cols["_meta"] = {"blas_threads": blas, "seconds": time.perf_counter() - t0, "pid": os.getpid()}
    return cols


def _simulate_chunk(spec: SweepSpec, start: int, stop: int) -> dict[str, Any]:
    settings = _run_settings(spec.settings)
    ens = spec.ensemble
    rows = np.arange(start, stop)
    m = rows.size
    design = _design(spec.model, settings)
    out: dict[str, list[Any]] = {"sample": [], "scenario": [], "controller": [], "unstable": [], "radius": []}
    for c in OUT_METRICS:
        out[c] = []
    radii = {
        name: linear_radius(name, design, settings, ens.plants(rows)) if spec.plant == "simple" else np.full(m, np.nan)
        for name in spec.controllers
    }
    for sc in spec.scenarios:
        for name in spec.controllers:
            if spec.plant == "simple":
                res = run_batch(
                    name,
                    spec.model,
                    settings,
                    ens.plants(rows),
                    sc,
                    ens.noise_seed[rows],
                    tau_w=_tau_w(spec, sc, ens.turb_seed[rows]),
                    design=design,
                )
                met = batch_metrics(res)
            else:
                met = _motors_metrics(spec, settings, sc, name, rows)
            out["sample"].append(rows)
            out["scenario"].append(np.full(m, sc.name, dtype=object))
            out["controller"].append(np.full(m, name, dtype=object))
            r = radii[name]
            out["radius"].append(r)
            out["unstable"].append(r >= 1.0)
            for c in OUT_METRICS:
                out[c].append(np.asarray(met[c], dtype=float))
    return {k: np.concatenate(v) for k, v in out.items()}


def _motors_metrics(spec: SweepSpec, settings: Settings, sc: Scenario, name: str, rows: np.ndarray) -> dict[str, Any]:
    """The motors plant: a per-sample loop of the single-run simulator (MotorPlant is not batched)."""
    from cwstab.controllers.factory import build_controllers
    from cwstab.simulate.closed_loop import make_plant, simulate

    ens = spec.ensemble
    ctrl = build_controllers(spec.model, settings, [name])[name]
    cols: dict[str, list[float]] = {c: [] for c in OUT_METRICS}
    for i in rows.tolist():
        s_i = sample_settings(settings, ens, i, plant="motors")
        sc_i = sample_scenario(sc, ens, i)
        res = simulate(ctrl, make_plant(ens.model(i), s_i, ctrl.Ts), sc_i, s_i)
        row = compute_metrics(res).row()
        row.setdefault("rejected_samples", ctrl.rejected_samples)
        row.setdefault("sensor_failures", ctrl.sensor_failures)
        row["torque_rms_Nm"] = float(np.sqrt(np.mean(res.tau_applied**2)))
        for c in OUT_METRICS:
            cols[c].append(float(row[c]))
    return {c: np.asarray(v) for c, v in cols.items()}


def sample_settings(settings: Settings, ens: Ensemble, i: int, plant: str = "simple") -> Settings:
    """The single-run settings of sample ``i`` (its noise seed; its motors and plant kind)."""
    s = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, seed=int(ens.noise_seed[i])))
    if plant == "motors":
        s = dataclasses.replace(
            s, motors=ens.motors(settings.motors, i), sim=dataclasses.replace(s.sim, plant="motors")
        )
    return s


def sample_scenario(sc: Scenario, ens: Ensemble, i: int) -> Scenario:
    """Scenario ``sc`` as sample ``i`` sees it (its own turbulence realisation)."""
    if isinstance(sc.disturbance, Turbulence):
        return dataclasses.replace(sc, disturbance=sc.disturbance.with_seed(int(ens.turb_seed[i])))
    return sc


@dataclass(frozen=True, eq=False)
class SweepRun:
    """The raw result of a sweep: columns in plan order, and how it ran."""

    columns: dict[str, np.ndarray]
    spec: SweepSpec
    seconds: float
    steps: int
    workers: int
    where: str
    blas_threads: int
    chunks: int
    pids: tuple[int, ...] = ()
    """Processes that ran the chunks (the result's, not necessarily every worker's)."""


def run_sweep(
    spec: SweepSpec,
    *,
    chunk_size: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    on_chunk: Callable[[int, Any], None] | None = None,
) -> SweepRun:
    """Run every chunk of ``spec`` and assemble the columns (see the module docstring).

    Parameters
    ----------
    spec : SweepSpec
        What to run.
    chunk_size, workers, scheduler : optional
        Override ``[sweep]``; ``scheduler`` empty or None with ``workers = 1`` runs in this process.
    progress : callable, optional
        See :data:`ProgressFn`.
    on_chunk : callable, optional
        Called with (chunks done, the Dask client or None) after each chunk (tests kill a worker here).
    """
    sw = spec.settings.sweep
    size = chunk_size or sw.chunk_size
    chunks = plan_chunks(spec.ensemble.n, size)
    total = spec.steps(spec.ensemble.n)
    sched = scheduler if scheduler is not None else sw.scheduler
    n_workers = workers if workers is not None else sw.workers
    if n_workers == 0:
        n_workers = len(os.sched_getaffinity(0))
    t0 = time.perf_counter()
    done = 0
    results: list[dict[str, Any]]
    where = "this process"
    if not sched and (n_workers <= 1 or len(chunks) == 1):
        results = []
        for i, (a, b) in enumerate(chunks):
            results.append(run_chunk(spec, a, b))
            done += spec.steps(b - a)
            if progress:
                progress(done, total)
            if on_chunk:
                on_chunk(i + 1, None)
        n_workers = 1
    else:
        results, n_workers, where = _run_dask(spec, chunks, sched, n_workers, progress, on_chunk, total)
    cols: dict[str, np.ndarray] = {}
    for k in results[0]:
        if k != "_meta":
            cols[k] = np.concatenate([r[k] for r in results])
    # canonical order, whatever the chunking: scenario, controller (the sweep's orders), sample
    sc_i = {sc.name: i for i, sc in enumerate(spec.scenarios)}
    ct_i = {c: i for i, c in enumerate(spec.controllers)}
    order = np.lexsort(
        (
            cols["sample"],
            np.array([ct_i[c] for c in cols["controller"]]),
            np.array([sc_i[c] for c in cols["scenario"]]),
        )
    )
    cols = {k: v[order] for k, v in cols.items()}
    blas = max(int(r["_meta"]["blas_threads"]) for r in results)
    pids = tuple(sorted({int(r["_meta"]["pid"]) for r in results}))
    return SweepRun(cols, spec, time.perf_counter() - t0, total, n_workers, where, blas, len(chunks), pids)


def _connect(scheduler: str) -> Any:
    from distributed import Client

    if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        raise ConfigError(f"--scheduler {scheduler!r}: expected an address like tcp://host:8786")
    try:
        return Client(scheduler, timeout="3s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({msg[:160]})") from None


def _run_dask(
    spec: SweepSpec,
    chunks: Sequence[tuple[int, int]],
    scheduler: str,
    n_workers: int,
    progress: ProgressFn | None,
    on_chunk: Callable[[int, Any], None] | None,
    total: int,
) -> tuple[list[dict[str, Any]], int, str]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = _connect(scheduler)
        where = f"Dask cluster {scheduler}"
    else:
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        )
        client = Client(cluster, set_as_default=False)
        where = f"local Dask cluster ({n_workers} processes)"
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        spec_f = client.scatter(spec, broadcast=True, hash=False)
        token = uuid.uuid4().hex[:8]
        futs = [
            client.submit(run_chunk, spec_f, a, b, key=f"cwstab-sweep-{token}-{i}", retries=3, pure=False)
            for i, (a, b) in enumerate(chunks)
        ]
        steps = {f.key: spec.steps(b - a) for f, (a, b) in zip(futs, chunks, strict=True)}
        done = 0
        with client.as_current():
            for n_done, fut in enumerate(as_completed(futs, raise_errors=False), start=1):
                if fut.status == "error":
                    exc = fut.exception()
                    if isinstance(exc, CwstabError):
                        raise exc
                    raise ConfigError(f"sweep: a chunk failed on the cluster ({type(exc).__name__}: {exc})")
                done += steps[fut.key]
                if progress:
                    progress(done, total)
                if on_chunk:
                    on_chunk(n_done, client)
            results = client.gather(futs)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return list(results), n_workers, where


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (95 % by default)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)
