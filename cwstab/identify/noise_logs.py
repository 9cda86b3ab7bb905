"""The noise of an identification's logs (:func:`identify_noise`): what ``[noise]`` of model.toml holds.

- **Angle**: per estimation log, the white σ (:func:`cwstab.identify.noise.white_sigma`) of the output-error
  residual ``y − ŷ`` (when the fit's residual is at the log's own rate; else of the measured roll itself, whose
  motion the second difference cancels just as well), pooled over the logs; as a cross-check, the σ of each
  log's leading rest segment (inputs constant from the first sample) about a fitted line. The quantisation
  step when the roll values lie on a grid.
- **Gyro**: a log with a roll-rate channel (a PX4 ULog's ``sensor_combined.gyro_rad[0]``, at its own rate, in
  the log's span; or a ``rate`` array on the log) gets :func:`cwstab.identify.noise.gyro_noise`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.identify.noise import GyroNoise, SigmaEstimate, gyro_noise, pooled, quantum, rest_sigma, white_sigma
from cwstab.logs import RollLog
from cwstab.validate import FloatArray

GYRO_TOPICS = (("sensor_combined", "gyro_rad[0]"), ("vehicle_angular_velocity", "xyz[0]"))
"""ULog roll-rate fields tried in this order: the raw (calibrated) gyro first, the bias-corrected, filtered one last."""


@dataclass(frozen=True)
class NoiseResult:
    """The identified noise of the logs (rad, rad/s, s); ``None`` where a channel is absent or too short."""

    angle: SigmaEstimate | None
    """Pooled white σ of the roll angle, rad."""
    angle_logs: tuple[tuple[str, SigmaEstimate, str], ...] = ()
    """(log name, σ, what it was computed from: ``"residual"`` or ``"roll"``) per estimation log."""
    angle_rest: SigmaEstimate | None = None
    """Pooled σ of the leading rest segments (a cross-check), rad."""
    angle_quantum: float | None = None
    """Quantisation step of the roll, rad, when visible."""
    gyro: GyroNoise | None = None
    gyro_signal: str = ""
    notes: tuple[str, ...] = ()


def _rest_segment(lg: RollLog) -> FloatArray | None:
    changed = np.flatnonzero((lg.tau_m != lg.tau_m[0]) | (lg.tau_d != lg.tau_d[0]))
    end = int(changed[0]) if changed.size else lg.n
    return lg.theta[:end] if end >= 50 else None


def ulog_gyro(path: str, span: Sequence[float] | None) -> tuple[FloatArray, float, str] | None:
    """The roll-rate samples of a PX4 ULog in ``span`` (s from the log start), their sample time and the field.

    None when the log has none of :data:`GYRO_TOPICS` (or fewer than 20 samples in the span).
    """
    from cwstab.ulog import _open, _secs

    ulog = _open(Path(path))
    for topic, fld in GYRO_TOPICS:
        ds = next((d for d in ulog.data_list if d.name == topic and d.multi_id == 0 and fld in d.data), None)
        if ds is None:
            continue
        t = _secs(ulog, ds.data["timestamp"])
        w = np.asarray(ds.data[fld], dtype=float)
        keep = np.isfinite(w) & np.isfinite(t)
        if span is not None:
            keep &= (t >= float(span[0])) & (t <= float(span[1]))
        if np.count_nonzero(keep) < 20:
            continue
        t, w = t[keep], w[keep]
        return w, float(np.median(np.diff(t))), f"{topic}.{fld}"
    return None


def _gyro_of(lg: RollLog) -> tuple[FloatArray, float, str] | None:
    if lg.rate is not None:
        return np.asarray(lg.rate, dtype=float), lg.Ts, "roll rate column"
    if lg.source.get("format") == "PX4 ULog":
        from cwstab.errors import LogError
        from cwstab.ulog import CORRUPT

        span = lg.source.get("span_s")
        try:
            return ulog_gyro(lg.path, span if isinstance(span, list | tuple) else None)
        except (LogError, *CORRUPT):  # the fit stands without the gyro; a damaged rate topic is no reason to fail
            return None
    return None


def identify_noise(logs: Sequence[RollLog], traces: Sequence[Any] = ()) -> NoiseResult:
    """The noise of the estimation ``logs``, using the fit's ``traces`` (:class:`cwstab.identify.result.Trace`)."""
    per_log: list[tuple[str, SigmaEstimate, str]] = []
    rests: list[SigmaEstimate] = []
    notes: list[str] = []
    quanta: list[float | None] = []
    for lg in logs:
        tr = next((t for t in traces if t.name == lg.name and t.role == "estimation" and t.quantity == "roll"), None)
        if tr is not None and tr.y.size == lg.n:
            est, what = white_sigma(tr.y - tr.yhat), "residual"
        else:
            est, what = white_sigma(lg.theta), "roll"
        if est is not None:
            per_log.append((lg.name, est, what))
            if not est.white:
                notes.append(
                    f"{lg.name}: the roll noise is not white at the log's rate (first differences give "
                    f"{est.first_difference:.3g} rad, second {est.value:.3g} rad): correlated over a few samples "
                    "(a filtered attitude?); the white σ understates the noise a slower reading sees"
                )
        seg = _rest_segment(lg)
        r = rest_sigma(seg) if seg is not None else None
        if r is not None:
            rests.append(r)
        unit = math.pi / 180.0 if lg.roll_unit == "deg" else 1.0
        q = quantum(lg.theta / unit)
        quanta.append(None if q is None else q * unit)
    angle = pooled([e for _, e, _ in per_log])
    rest = pooled(rests)
    if angle is not None and rest is not None and (rest.high < angle.low or rest.low > angle.high):
        notes.append(
            f"the rest segments' σ {rest.value:.3g} rad [{rest.low:.3g}, {rest.high:.3g}] and the residuals' white σ "
            f"{angle.value:.3g} rad [{angle.low:.3g}, {angle.high:.3g}] disagree: the rest is not still, or the noise "
            "is not white"
        )
    first = quanta[0] if quanta else None
    q0 = first if first is not None and all(q is not None and math.isclose(q, first) for q in quanta) else None
    gyro, signal = None, ""
    for lg in logs:
        got = _gyro_of(lg)
        if got is not None:
            gyro, signal = gyro_noise(got[0], got[1]), got[2]
            if gyro is not None:
                signal = f"{lg.name}: {signal}"
                if gyro.bias is None:
                    notes.append(f"{signal}: no rest segment of 2 s: bias and bias instability not identified")
                break
    return NoiseResult(angle, tuple(per_log), rest, q0, gyro, signal, tuple(notes))


def _deg(e: SigmaEstimate, unit: str) -> str:
    return f"{math.degrees(e.value):.4g} {unit} [{math.degrees(e.low):.4g}, {math.degrees(e.high):.4g}]"


def noise_summary(nz: NoiseResult | None) -> list[str]:
    """One line per identified quantity, in degrees, with the 95 % intervals (the CLI and identify.md)."""
    if nz is None:
        return []
    out: list[str] = []
    if nz.angle is not None:
        white = "" if nz.angle.white else "; NOT white at the log's rate"
        out.append(f"noise: angle σ {_deg(nz.angle, '°')} (white, per sample, {nz.angle.n} samples{white})")
    if nz.angle_rest is not None:
        out.append(f"noise: angle σ at rest {_deg(nz.angle_rest, '°')} (leading rest segments, a cross-check)")
    if nz.angle_quantum is not None:
        out.append(f"noise: angle quantisation {math.degrees(nz.angle_quantum):.4g}°")
    g = nz.gyro
    if g is not None:
        out.append(f"noise: gyro {nz.gyro_signal} at {1.0 / g.Ts:.4g} Hz: white σ {_deg(g.sigma, '°/s')}")
        if g.sigma_avg is not None:
            out.append(f"noise: gyro averaged over {g.avg_s:g} s: σ {_deg(g.sigma_avg, '°/s')}")
        if g.bias is not None and g.bias_low is not None and g.bias_high is not None:
            out.append(
                f"noise: gyro bias {math.degrees(g.bias):.4g} °/s [{math.degrees(g.bias_low):.4g}, "
                f"{math.degrees(g.bias_high):.4g}] over {g.rest_s:.3g} s of rest"
            )
        bi, lo, hi = g.bias_instability, g.bias_instability_low, g.bias_instability_high
        if bi is not None and lo is not None and hi is not None:
            bound = "" if g.floor_reached else " (an upper bound: σ_A still falling at the longest τ)"
            out.append(
                f"noise: gyro bias instability {math.degrees(bi):.3g} °/s [{math.degrees(lo):.3g}, "
                f"{math.degrees(hi):.3g}] at τ = {g.bias_instability_tau_s:.3g} s{bound}"
            )
    out += [f"noise: {n}" for n in nz.notes]
    return out
