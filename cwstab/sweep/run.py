"""Run a sweep: the ensemble cut into chunks, each chunk simulated by the batched engine, locally or on Dask.

A chunk is a contiguous range of samples; it runs every scenario × controller of the sweep on its samples
and returns one column array per output column. Chunks are fixed by ``[sweep] chunk_size`` alone and every
sample carries its own seeds, so the result is the same whatever the number of workers, and whichever worker
(re)runs a chunk: a killed worker costs only its chunk, which Dask reschedules. The rows are assembled in one
canonical order (scenario, controller, sample), never in completion order.

Execution: ``workers = 1`` runs the chunks in this process; otherwise a ``dask.distributed.LocalCluster`` of
single-threaded worker processes on 127.0.0.1, or the cluster at ``scheduler`` (``tcp://host:port``, checked
and connected by :mod:`cwstab.sweep.scheduler`; a scheduler lost mid-sweep keeps the chunks done and either
raises :class:`SweepLost` or runs the rest here, ``fallback``, :mod:`cwstab.sweep.cluster`). In every
worker the chunk runs under ``threadpoolctl.threadpool_limits(1)`` (the engine is element-wise; more BLAS
threads only compete for the cores), and the chunk reports the BLAS thread count it saw.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.errors import CwstabError
from cwstab.metrics import METRIC_COLUMNS, compute_metrics, plant_settling
from cwstab.metrics_batch import EXTRA_COLUMNS, batch_metrics
from cwstab.model import RollModel
from cwstab.simulate.batch import BatchTorqueFn, run_batch
from cwstab.simulate.scenarios import Scenario
from cwstab.simulate.turbulence import BatchTurbulence, Turbulence
from cwstab.sweep.ensemble import Ensemble
from cwstab.sweep.scheduler import CONNECT_TIMEOUT_S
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
    cols["_meta"] = {"blas_threads": blas, "seconds": time.perf_counter() - t0, "process": os.getpid()}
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
                met = batch_metrics(res, plant_settling(spec.model, settings))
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
        row = compute_metrics(res, plant_settling(spec.model, settings)).row()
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


FALLBACKS = ("none", "local")
"""``--fallback``: what a sweep does when its Dask scheduler is lost (exit 2, or run the missing chunks here)."""


class SweepLost(CwstabError, RuntimeError):
    """The Dask scheduler was lost mid-sweep; ``partial`` holds the chunks that were done (None if none)."""

    def __init__(self, message: str, partial: SweepRun | None, missing: int, done: int) -> None:
        super().__init__(message)
        self.partial = partial
        self.missing = missing
        self.done = done


def run_sweep(
    spec: SweepSpec,
    *,
    chunk_size: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    on_chunk: Callable[[int, Any], None] | None = None,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    fallback: str = "none",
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
    connect_timeout_s : float
        Longest wait, s, for each step of reaching ``scheduler`` (connection, handshake, a first worker) and
        for a lost scheduler to come back (see :mod:`cwstab.sweep.scheduler`).
    fallback : str
        ``"none"``: a scheduler lost mid-sweep raises :class:`SweepLost` (the chunks done in it);
        ``"local"``: the missing chunks run in this process and the sweep completes.
    """
    from cwstab.validate import check_choice

    fallback = check_choice("--fallback", fallback, FALLBACKS)
    sw = spec.settings.sweep
    size = chunk_size or sw.chunk_size
    chunks = plan_chunks(spec.ensemble.n, size)
    total = spec.steps(spec.ensemble.n)
    sched = scheduler if scheduler is not None else sw.scheduler
    n_workers = workers if workers is not None else sw.workers
    if n_workers == 0:
        n_workers = len(os.sched_getaffinity(0))
    t0 = time.perf_counter()
    results: dict[int, dict[str, Any]] = {}
    where = "this process"
    if not sched and (n_workers <= 1 or len(chunks) == 1):
        _run_here(spec, chunks, range(len(chunks)), results, progress, on_chunk, total)
        n_workers = 1
    else:
        from cwstab.sweep.cluster import run_on_dask

        got = run_on_dask(run_chunk, spec, chunks, sched, n_workers, progress, on_chunk, total, connect_timeout_s)
        results, n_workers, where = got.results, got.workers, got.where
        missing = [i for i in range(len(chunks)) if i not in results]
        if missing:
            samples = sum(chunks[i][1] - chunks[i][0] for i in missing)
            what = f"{got.lost} after {len(results)} of {len(chunks)} chunks"
            if fallback == "none":
                partial = (
                    _assemble(spec, results, time.perf_counter() - t0, n_workers, where, len(chunks))
                    if results
                    else None
                )
                raise SweepLost(
                    f"sweep: {what}: {len(missing)} chunks ({samples} samples) missing "
                    "(--fallback local runs them in this process)",
                    partial,
                    len(missing),
                    len(results),
                )
            _run_here(spec, chunks, missing, results, progress, None, total)
            where += f"; {len(missing)} of {len(chunks)} chunks run in this process ({what})"
    return _assemble(spec, results, time.perf_counter() - t0, n_workers, where, len(chunks))


def _run_here(
    spec: SweepSpec,
    chunks: Sequence[tuple[int, int]],
    which: Sequence[int],
    results: dict[int, dict[str, Any]],
    progress: ProgressFn | None,
    on_chunk: Callable[[int, Any], None] | None,
    total: int,
) -> None:
    """Run the chunks ``which`` in this process into ``results``."""
    for i in which:
        a, b = chunks[i]
        results[i] = run_chunk(spec, a, b)
        if progress:
            progress(sum(spec.steps(chunks[k][1] - chunks[k][0]) for k in results), total)
        if on_chunk:
            on_chunk(len(results), None)


def _assemble(
    spec: SweepSpec, done: dict[int, dict[str, Any]], seconds: float, workers: int, where: str, n_chunks: int
) -> SweepRun:
    """The columns of the chunks ``done`` in the canonical order (scenario, controller, sample)."""
    results = [done[i] for i in sorted(done)]
    cols: dict[str, np.ndarray] = {}
    for k in results[0]:
        if k != "_meta":
            cols[k] = np.concatenate([r[k] for r in results])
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
    pids = tuple(sorted({int(r["_meta"]["process"]) for r in results}))
    n_samples = sum(int(np.unique(r["sample"]).size) for r in results)
    return SweepRun(cols, spec, seconds, spec.steps(n_samples), workers, where, blas, n_chunks, pids)


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n (95 % by default)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)
