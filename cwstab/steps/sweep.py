"""The sweep step: model.toml (+ its covariance) + settings + options → the ensemble's runs and their files."""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cwstab.config import Settings, load_settings, with_tau_max
from cwstab.errors import ConfigError
from cwstab.fileio import check_output_path
from cwstab.model import RollModel
from cwstab.registry import PLANTS, names
from cwstab.steps.inputs import load_model, plant_settings
from cwstab.sweep.ensemble import read_covariance
from cwstab.sweep.outputs import write_sweep_outputs
from cwstab.sweep.run import FALLBACKS, ProgressFn, SweepLost
from cwstab.sweep.scheduler import CONNECT_TIMEOUT_S, check_address, check_timeout
from cwstab.sweep.spec import SweepResult, build_spec, sweep, with_sweep
from cwstab.validate import check_choice, check_scalar


@dataclass(frozen=True)
class SweepRequest:
    """The options of ``cwstab sweep`` (None = the ``[sweep]`` / config value)."""

    out: Path | None
    model_path: Path | None = None
    config: Path | None = None
    delay: float | None = None
    samples: int | None = None
    seed: int | None = None
    source: str | None = None
    scenarios: Sequence[str] | None = None
    controllers: Sequence[str] | None = None
    plant: str | None = None
    imu_sigma_deg: float | None = None
    chunk_size: int | None = None
    workers: int | None = None
    scheduler: str | None = None
    connect_timeout: float | None = None
    """Seconds for each step of reaching the scheduler (None = :data:`~cwstab.sweep.scheduler.CONNECT_TIMEOUT_S`)."""
    fallback: str | None = None
    """A scheduler lost mid-sweep: ``none`` (exit 2, the chunks done kept) or ``local`` (None = ``none``)."""
    tau_max: float | None = None


NOMINAL_SPREAD_REL = 0.10
"""Relative σ of J, K and B a sweep of the nominal wing samples when no model.toml gives a covariance."""
NOMINAL_SPREAD_TD_SAMPLES = 2.0 / 3.0
"""σ of Td in that case, MPC samples (``[mpc] Ts``): with :data:`NOMINAL_SPREAD_REL`, ±3 σ is the design
review's robustness grid (J, K, B × 0.7 … 1.3, Td ± 2 samples, :mod:`cwstab.design.margins`)."""


@dataclass(frozen=True, eq=False)
class SweepRun:
    """The finished sweep and the files written."""

    result: SweepResult
    files: tuple[Path, ...]


def request_settings(req: SweepRequest) -> Settings:
    """The settings of the request: the config with the options applied (validated)."""
    settings = load_settings(req.config)
    for name, v in (("--samples", req.samples), ("--chunk-size", req.chunk_size)):
        if v is not None and v < 1:
            raise ConfigError(f"{name}: expected >= 1, got {v}")
    settings = with_sweep(
        settings,
        samples=req.samples,
        seed=req.seed,
        source=req.source,
        scenarios=tuple(req.scenarios) if req.scenarios else None,
        controllers=tuple(req.controllers) if req.controllers else None,
        chunk_size=req.chunk_size,
        workers=req.workers,
        scheduler=req.scheduler,
    )
    if req.plant is not None:
        plant = check_choice("--plant", req.plant, names(PLANTS))
        settings = dataclasses.replace(settings, sim=dataclasses.replace(settings.sim, plant=plant))
    settings = with_tau_max(settings, req.tau_max)
    if settings.sweep.scheduler:
        check_address(settings.sweep.scheduler)  # a malformed address is refused before any work
    if req.imu_sigma_deg is not None:
        sigma = check_scalar("--imu-sigma-deg", req.imu_sigma_deg, low=0.0)
        settings = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=sigma))
    return settings


def nominal_spread(settings: Settings, model: RollModel) -> Settings:
    """``settings`` with the default spread of the nominal wing for each of J, K, B, Td without a distribution.

    Only with ``[sweep] source = "covariance"`` (the default), which a model without a model.toml cannot
    give: J, K, B ``normal(value, 10 % of it)``, Td ``normal(Td, 2/3 sample)`` (see
    :data:`NOMINAL_SPREAD_TD_SAMPLES`); the sweep's summary states the distributions.
    """
    sw = settings.sweep
    if sw.source != "covariance":
        return settings
    sigma = {"J": NOMINAL_SPREAD_REL * model.J, "K": NOMINAL_SPREAD_REL * model.K, "B": NOMINAL_SPREAD_REL * model.B}
    sigma["Td"] = NOMINAL_SPREAD_TD_SAMPLES * settings.mpc.Ts
    value = {"J": model.J, "K": model.K, "B": model.B, "Td": model.delay}
    dist = {p: f"normal({value[p]:.6g}, {sigma[p]:.6g})" for p in sigma if not getattr(sw, p)}
    return with_sweep(settings, **dist)


def sweep_step(
    req: SweepRequest,
    progress: ProgressFn | None = None,
    on_total: Callable[[int], None] | None = None,
    on_chunk: Callable[[int, Any], None] | None = None,
) -> SweepRun:
    """Validate everything (before any simulation), run the sweep, write its outputs into ``req.out``.

    ``on_total`` is called once with the closed-loop steps the sweep will run, after validation; ``on_chunk``
    as in :func:`cwstab.sweep.run.run_sweep`.
    """
    if req.out is not None:
        check_output_path("--out", req.out, [req.model_path, req.config], directory=True)
    timeout = check_timeout(req.connect_timeout) if req.connect_timeout is not None else CONNECT_TIMEOUT_S
    fallback = check_choice("--fallback", req.fallback or "none", FALLBACKS)
    model, _ = load_model(req.model_path, req.delay)
    settings, _ = plant_settings(  # the σ and the plant-scaled defaults, as cwstab design would choose them
        request_settings(req), model, req.model_path, req.config, sigma_explicit=req.imu_sigma_deg is not None
    )
    if req.model_path is None:  # the nominal wing has no identified covariance: the documented default spread
        settings = nominal_spread(settings, model)
    cov = read_covariance(req.model_path) if req.model_path is not None else None
    spec = build_spec(model, settings, cov)  # distributions, covariance, scenarios, controllers
    if on_total is not None:
        on_total(spec.steps(spec.ensemble.n))
    try:
        result = sweep(
            model,
            settings,
            req.model_path,
            progress=progress,
            on_chunk=on_chunk,
            connect_timeout_s=timeout,
            fallback=fallback,
        )
    except SweepLost as exc:
        raise SweepLost(_keep_partial(exc, req), exc.partial, exc.missing, exc.done) from None
    files = tuple(write_sweep_outputs(result, req.out)) if req.out is not None else ()
    return SweepRun(result, files)


PARTIAL_FILE = "sweep.partial.parquet"
"""The rows of the chunks done before a lost scheduler (no sweep.parquet: the set is not complete)."""


def _keep_partial(exc: SweepLost, req: SweepRequest) -> str:
    """Write the chunks done into ``req.out``/:data:`PARTIAL_FILE` (atomically); the message saying so."""
    if exc.partial is None:
        return f"{exc}; no chunk was done"
    if req.out is None:
        return f"{exc}; the {exc.done} chunks done are not kept (no --out)"
    from cwstab.fileio import atomic_write_bytes
    from cwstab.sweep.results import sweep_frame

    table = sweep_frame(exc.partial, f" --model {req.model_path}" if req.model_path is not None else "")
    buf = io.BytesIO()
    table.to_parquet(buf, engine="pyarrow", index=False, compression="zstd")
    req.out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(req.out / PARTIAL_FILE, buf.getvalue())
    return f"{exc}; the {exc.done} chunks done ({len(table)} rows) are in {req.out / PARTIAL_FILE}"
