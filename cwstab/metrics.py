"""Performance metrics of one closed-loop run.

Settling time (the definition used everywhere in cwstab)
--------------------------------------------------------
The signal is the *true* wingtip displacement e(t) = θ(t)·d/2 (the simulator knows it; the
measured one carries the IMU noise). For each disturbance edge t_e of the scenario, the window
runs to the next edge (or the end of the run). In it:

* the peak is P = max |e| over the window;
* the band is b = max(band_frac·P, noise_factor·σ_tip, min_band_m), where σ_tip = σ_θ·d/2 is
  the IMU noise expressed at the wingtip (the noise floor: a displacement inside it cannot be
  told from sensor noise in one sample; it is the same for every controller, so a controller
  that amplifies noise is not rewarded with a looser band);
* the settling time is t_s − t_e, where t_s is the first sample after which |e| <= b up to the end
  of the window, provided the wing then stays in the band for at least ``min_dwell_s``;
  otherwise the edge *did not settle* and its settling time is ``inf``.

Defaults: band_frac = 5 %, noise_factor = 1, min_band_m = 1 mm, min_dwell_s = 1 s. The run's
``settling_time_s`` is the worst (largest) over its edges (square gust: every on/off edge);
the mean and the per-edge values are kept too. With no edge at all it is NaN.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult
from cwstab.validate import FloatArray, check_scalar

METRIC_COLUMNS = (
    "settling_time_s",
    "peak_tip_m",
    "iae_m_s",
    "rms_tip_m",
    "max_torque_Nm",
    "saturated_frac",
    "qp_fallbacks",
    "step_ms_median",
    "step_ms_p99",
    "rejected_samples",
    "sensor_failures",
)
"""The metric columns of ``metrics.csv``, in order (after ``scenario, controller``)."""
IMU_COLUMNS = ("imu_isolations", "imu_recoveries")
"""Columns ``metrics.csv`` adds after :data:`METRIC_COLUMNS` only when a row ran the two-IMU estimator
(:mod:`cwstab.estimators.imu.isolation`); empty for the other rows of that file."""


@dataclass(frozen=True)
class SettlingSpec:
    """How the settling band is built (see the module docstring)."""

    band_frac: float = 0.05
    """Band as a fraction of the peak |tip displacement| after the edge."""
    noise_factor: float = 1.0
    """Band at least this many times the IMU noise σ at the wingtip (σ_θ·d/2)."""
    min_band_m: float = 1e-3
    """Band never narrower than this, m."""
    min_dwell_s: float = 1.0
    """The wing must stay in the band at least this long before the window ends, s."""
    quiet_start_s: float = 1.0
    """Start of the quiet lead-in (before the first edge) whose RMS is reported, s."""

    def __post_init__(self) -> None:
        check_scalar("settling.band_frac", self.band_frac, low=0.0, high=1.0)
        check_scalar("settling.noise_factor", self.noise_factor, low=0.0)
        check_scalar("settling.min_band_m", self.min_band_m, low=0.0)
        check_scalar("settling.min_dwell_s", self.min_dwell_s, low=0.0)
        check_scalar("settling.quiet_start_s", self.quiet_start_s, low=0.0)


def plant_settling(model: RollModel, settings: Settings) -> SettlingSpec:
    """The settling band of ``model``'s plant: :class:`SettlingSpec`'s floor, dwell and lead-in scaled with the
    plant (:func:`cwstab.design.defaults.settling_scales`; on the paper's wing exactly the class defaults)."""
    from cwstab.design.defaults import settling_scales

    return SettlingSpec(**settling_scales(model, settings))


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run (units in the names)."""

    settling_time_s: float
    """Worst settling time over the disturbance edges, s (inf: did not settle; NaN: no edge)."""
    settling_mean_s: float
    """Mean over the edges, s (inf if any did not settle)."""
    settling_per_edge_s: tuple[float, ...]
    """Per edge, in order, s."""
    band_m: tuple[float, ...]
    """Settling band half-width per edge, m."""
    quiet_rms_m: float
    """RMS true tip displacement over the quiet lead-in (sensor noise only), m; NaN if none."""
    peak_tip_m: float
    """max |θ·d/2| over the run, m."""
    iae_m_s: float
    """∫|θ·d/2| dt over the run (rectangle rule at Ts), m·s."""
    rms_tip_m: float
    """RMS of θ·d/2 over the run, m."""
    max_torque_Nm: float
    """max |applied torque|, N·m."""
    saturated_frac: float
    """Fraction of samples whose command is at ±τmax (within 1e-6 relative)."""
    qp_fallbacks: int
    """QP failures that fell back to the explicit law."""
    step_ms_median: float
    """Median wall time of one controller step, ms."""
    step_ms_p99: float
    """99th percentile of the controller step time, ms."""
    rejected_samples: int = 0
    """Roll readings the sensor gate rejected (docs/safety.md)."""
    sensor_failures: int = 0
    """Sensor failures the gate declared (a run of rejections of ``safety.failure_after_s``)."""
    imu_isolations: int | None = None
    """Times the two-IMU estimator isolated an IMU (None: no such estimator ran)."""
    imu_recoveries: int | None = None
    """Times it re-admitted an isolated IMU (None: no such estimator ran)."""

    def row(self) -> dict[str, float | int]:
        """The ``metrics.csv`` columns of this run (:data:`IMU_COLUMNS` only when the two-IMU estimator ran)."""
        out: dict[str, float | int] = {c: getattr(self, c) for c in METRIC_COLUMNS}
        for c in IMU_COLUMNS:
            v = getattr(self, c)
            if v is not None:
                out[c] = v
        return out


def settling_times(
    t: FloatArray,
    e: FloatArray,
    edges: FloatArray,
    noise_sigma_m: float = 0.0,
    spec: SettlingSpec | None = None,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per-edge settling times (s) of signal ``e`` (m) sampled at ``t`` (s), and the bands used (m).

    Parameters
    ----------
    t, e : arrays
        Sample times, s, and the signal (true wingtip displacement), m.
    edges : array
        Disturbance-change times, s.
    noise_sigma_m : float
        IMU noise σ at the wingtip, m (the noise floor).
    spec : SettlingSpec, optional
        Band parameters; see the module docstring for the definition.
    """
    spec = spec or SettlingSpec()
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(e, dtype=float))
    edges = np.sort(np.asarray(edges, dtype=float))
    bounds = [*edges.tolist(), math.inf]
    times: list[float] = []
    bands: list[float] = []
    for t_e, t_next in itertools.pairwise(bounds):
        win = (t >= t_e) & (t < t_next)
        if not np.any(win):
            times.append(math.nan)
            bands.append(math.nan)
            continue
        tw, aw = t[win], a[win]
        band = max(spec.band_frac * float(aw.max()), spec.noise_factor * noise_sigma_m, spec.min_band_m)
        bands.append(band)
        outside = np.flatnonzero(aw > band)
        if outside.size == 0:
            times.append(0.0)
            continue
        last = int(outside[-1])
        if last + 1 >= tw.size:
            times.append(math.inf)
            continue
        t_s = float(tw[last + 1])
        times.append(t_s - t_e if float(tw[-1]) - t_s >= spec.min_dwell_s - 1e-9 else math.inf)
    return tuple(times), tuple(bands)


def quiet_rms(t: FloatArray, e: FloatArray, edges: FloatArray, start_s: float = 1.0) -> float:
    """RMS of ``e`` over [start_s, first edge), NaN when that lead-in is empty."""
    first = float(np.min(edges)) if np.size(edges) else math.inf
    quiet = (t >= start_s) & (t < first)
    return float(np.sqrt(np.mean(np.asarray(e)[quiet] ** 2))) if np.any(quiet) else math.nan


def compute_metrics(result: SimResult, spec: SettlingSpec | None = None) -> Metrics:
    """All metrics of ``result`` (see :class:`Metrics`; settling per the module docstring)."""
    spec = spec or SettlingSpec()
    sigma_tip = result.noise_sigma_rad * result.arm_m
    per_edge, bands = settling_times(result.t, result.tip, result.edges, sigma_tip, spec)
    finite_or_inf = [s for s in per_edge if not math.isnan(s)]
    worst = max(finite_or_inf) if finite_or_inf else math.nan
    mean = float(np.mean(finite_or_inf)) if finite_or_inf else math.nan
    tip = np.abs(result.tip)
    ms = result.step_ns.astype(float) / 1e6
    sat = np.abs(result.tau_cmd) >= result.tau_max * (1.0 - 1e-6)
    return Metrics(
        settling_time_s=float(worst),
        settling_mean_s=mean,
        settling_per_edge_s=per_edge,
        band_m=bands,
        quiet_rms_m=quiet_rms(result.t, result.tip, result.edges, spec.quiet_start_s),
        peak_tip_m=float(tip.max()) if tip.size else math.nan,
        iae_m_s=float(tip.sum() * result.Ts),
        rms_tip_m=float(np.sqrt(np.mean(tip**2))) if tip.size else math.nan,
        max_torque_Nm=float(np.abs(result.tau_applied).max()) if tip.size else math.nan,
        saturated_frac=float(sat.mean()) if tip.size else math.nan,
        qp_fallbacks=int(result.qp_fallbacks),
        step_ms_median=float(np.median(ms)) if ms.size else math.nan,
        step_ms_p99=float(np.percentile(ms, 99)) if ms.size else math.nan,
        rejected_samples=int(result.rejected_samples),
        sensor_failures=int(result.sensor_failures),
        imu_isolations=result.imu_isolations,
        imu_recoveries=result.imu_recoveries,
    )
