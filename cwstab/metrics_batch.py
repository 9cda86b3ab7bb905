"""The metrics of :mod:`cwstab.metrics` for the N runs of a :class:`~cwstab.simulate.batch.BatchResult` at once.

The same definitions as :func:`cwstab.metrics.compute_metrics` (settling band, worst edge, peak, IAE, RMS,
max torque, saturated fraction), vectorised over the rows; tests/test_batch.py checks them against it.
"""

from __future__ import annotations

import math

import numpy as np

from cwstab.errors import ConfigError
from cwstab.metrics import METRIC_COLUMNS, SettlingSpec
from cwstab.simulate.batch import BatchResult
from cwstab.validate import FloatArray

EXTRA_COLUMNS = ("rejected_samples", "sensor_failures", "torque_rms_Nm")
"""Reported next to the ``metrics.csv`` columns: the sensor gate's counters and the RMS applied torque (N·m)."""


def batch_settling(
    t: FloatArray, e: FloatArray, edges: FloatArray, noise_sigma_m: float, spec: SettlingSpec
) -> FloatArray:
    """Per-edge, per-row settling times (n_edges, N), s, of time-major ``e`` (n, N) — as
    :func:`cwstab.metrics.settling_times` computes them for one run."""
    a = np.abs(e)
    N = a.shape[1]
    edges = np.sort(np.asarray(edges, dtype=float))
    bounds = [*edges.tolist(), math.inf]
    out = np.full((edges.size, N), math.nan)
    for i in range(edges.size):
        win = (t >= bounds[i]) & (t < bounds[i + 1])
        if not np.any(win):
            continue
        tw, aw = t[win], a[win]
        peak = aw.max(axis=0)
        band = np.maximum(np.maximum(spec.band_frac * peak, spec.noise_factor * noise_sigma_m), spec.min_band_m)
        outside = aw > band[None, :]
        anyout = outside.any(axis=0)
        last = tw.size - 1 - np.argmax(outside[::-1], axis=0)
        t_s = tw[np.minimum(last + 1, tw.size - 1)]
        ok = (last + 1 < tw.size) & (float(tw[-1]) - t_s >= spec.min_dwell_s - 1e-9)
        out[i] = np.where(anyout, np.where(ok, t_s - bounds[i], math.inf), 0.0)
    return out


def batch_metrics(result: BatchResult, spec: SettlingSpec | None = None) -> dict[str, FloatArray]:
    """The ``metrics.csv`` columns (and the gate counters) per row, as :func:`compute_metrics` computes them."""
    spec = spec or SettlingSpec()
    sigma_tip = result.noise_sigma_rad * result.arm_m
    per_edge = batch_settling(result.t, result.tip, result.edges, sigma_tip, spec)
    N = result.tip.shape[1]
    valid = ~np.isnan(per_edge)
    worst = np.where(valid.any(axis=0), np.max(np.where(valid, per_edge, -np.inf), axis=0, initial=-np.inf), math.nan)
    tip = np.abs(result.tip)
    ms = result.step_ns / 1e6
    sat = np.abs(result.tau_cmd) >= result.tau_max * (1.0 - 1e-6)
    cols: dict[str, FloatArray] = {
        "settling_time_s": np.asarray(worst, dtype=float),
        "peak_tip_m": tip.max(axis=0),
        "iae_m_s": tip.sum(axis=0) * result.Ts,
        "rms_tip_m": np.sqrt(np.mean(tip**2, axis=0)),
        "max_torque_Nm": np.abs(result.tau_applied).max(axis=0),
        "saturated_frac": sat.mean(axis=0),
        "qp_fallbacks": result.qp_fallbacks.astype(float),
        "step_ms_median": np.full(N, float(np.median(ms))),
        "step_ms_p99": np.full(N, float(np.percentile(ms, 99))),
        "rejected_samples": result.rejected_samples.astype(float),
        "sensor_failures": result.sensor_failures.astype(float),
        "torque_rms_Nm": np.sqrt(np.mean(result.tau_applied**2, axis=0)),
    }
    missing = [c for c in METRIC_COLUMNS if c not in cols]
    if missing:  # a metric added to metrics.csv that the batch does not compute yet
        raise ConfigError(f"batch metrics: no batched form of {', '.join(missing)}")
    return cols
