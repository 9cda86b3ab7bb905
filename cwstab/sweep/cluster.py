"""The sweep's chunks on Dask: a local cluster, or the scheduler at ``--scheduler``, and a lost scheduler.

Each finished chunk's columns are fetched as soon as it finishes, so a scheduler lost mid-sweep (killed, its
host gone, the network cut) costs only the chunks not yet fetched: :func:`run_on_dask` returns the chunks it
has and names the loss, and :func:`cwstab.sweep.run.run_sweep` either runs the missing ones in this process
(``--fallback local``) or stops with how many are missing. A lost scheduler is noticed within Dask's own
reconnection window, which is the connection timeout given here.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from cwstab.errors import ConfigError, CwstabError
from cwstab.procs import Stopped, stop_signals_raise
from cwstab.sweep.scheduler import close, connect, quiet_logs


@dataclass(frozen=True, eq=False)
class DaskOutcome:
    """The chunks Dask returned (index → columns) and how it ran; ``lost`` names a loss ("" if none)."""

    results: dict[int, dict[str, Any]]
    workers: int
    where: str
    lost: str = ""


def _lost_errors() -> tuple[type[BaseException], ...]:
    from distributed.client import FutureCancelledError
    from distributed.comm.core import CommClosedError

    return (
        CommClosedError,
        FutureCancelledError,
        OSError,
        TimeoutError,
        asyncio.TimeoutError,
        concurrent.futures.CancelledError,
        asyncio.CancelledError,
    )


def run_on_dask(
    chunk_fn: Callable[..., dict[str, Any]],
    spec: Any,
    chunks: Sequence[tuple[int, int]],
    scheduler: str,
    n_workers: int,
    progress: Callable[[int, int], None] | None,
    on_chunk: Callable[[int, Any], None] | None,
    total: int,
    connect_timeout_s: float,
) -> DaskOutcome:
    """Run ``chunk_fn(spec, start, stop)`` of every chunk on Dask; the chunks done and, if lost, what happened."""
    from distributed import Client, LocalCluster

    cluster = None
    with quiet_logs(), contextlib.ExitStack() as guard:
        if scheduler:
            client = connect(scheduler, connect_timeout_s)
            where = f"Dask cluster {scheduler}"
        else:
            # SIGTERM/SIGHUP: one line and exit 2, the cluster and its worker processes shut down below
            guard.enter_context(stop_signals_raise("sweep", "its local Dask workers were ended"))
            cluster = LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.CRITICAL,  # worker errors reach us as task exceptions; no log noise on shutdown
            )
            client = Client(cluster, set_as_default=False)
            where = f"local Dask cluster ({n_workers} processes)"
        results: dict[int, dict[str, Any]] = {}
        lost = ""
        try:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            lost = _collect(client, chunk_fn, spec, chunks, results, progress, on_chunk, total)
        except _lost_errors() as exc:
            lost = _why(scheduler or "local", exc)
        except Stopped:
            # cwstab ends now: what the in-process scheduler's event loop still reports while the cluster is
            # torn down mid-chunk ("Task exception was never retrieved") is not the user's business
            for name in ("asyncio", "distributed", "tornado"):
                logging.getLogger(name).setLevel(logging.CRITICAL + 1)
            raise
        finally:
            close(client, connect_timeout_s)
            if cluster is not None:
                with contextlib.suppress(Exception):  # a cluster whose scheduler died: nothing left to close
                    cluster.close(timeout=connect_timeout_s)
    return DaskOutcome(results, n_workers, where, lost)


def _why(scheduler: str, exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"lost the Dask scheduler {scheduler} ({type(exc).__name__}{': ' + text[0][:100] if text else ''})"


def _collect(
    client: Any,
    chunk_fn: Callable[..., dict[str, Any]],
    spec: Any,
    chunks: Sequence[tuple[int, int]],
    results: dict[int, dict[str, Any]],
    progress: Callable[[int, int], None] | None,
    on_chunk: Callable[[int, Any], None] | None,
    total: int,
) -> str:
    """Submit every chunk and fetch each as it finishes into ``results``; "" or the loss."""
    from distributed import as_completed

    spec_f = client.scatter(spec, broadcast=True, hash=False)
    token = uuid.uuid4().hex[:8]
    futs = [
        client.submit(chunk_fn, spec_f, a, b, key=f"cwstab-sweep-{token}-{i}", retries=3, pure=False)
        for i, (a, b) in enumerate(chunks)
    ]
    index = {f.key: i for i, f in enumerate(futs)}
    done = 0
    with client.as_current():
        for fut in as_completed(futs, raise_errors=False):
            if fut.status == "error":
                exc = fut.exception()
                if isinstance(exc, CwstabError):
                    raise exc
                raise ConfigError(f"sweep: a chunk failed on the cluster ({type(exc).__name__}: {exc})")
            if fut.status != "finished":  # cancelled or lost: the scheduler is gone
                return f"lost the Dask scheduler ({fut.status} tasks)"
            i = index[fut.key]
            results[i] = fut.result()
            a, b = chunks[i]
            done += spec.steps(b - a)
            if progress:
                progress(done, total)
            if on_chunk:
                on_chunk(len(results), client)
    return ""
