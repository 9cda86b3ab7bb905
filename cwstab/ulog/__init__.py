"""PX4 ULog flight logs (``.ulg``) read with PX4's ``pyulog``: topics, armed spans, dropouts, and a :class:`RollLog`.

``load_ulog`` picks the roll from ``vehicle_attitude`` (quaternion → roll) or any ``topic.field`` in rad, and
the roll torque from ``vehicle_torque_setpoint.xyz[0]`` (newer PX4) or ``actuator_controls_0.control[0]``
(older PX4), scaled by ``torque_scale`` N·m per unit (without it: normalised units, said in ``[source]``).
By default the span is the longest armed one without a topic gap (:func:`choose_span`, its choice stated in a
note and in ``[source] span_choice``); ``--from/--to`` override it. The topics come at different rates; they
are aligned on the **controller's clock**: a uniform grid at the torque topic's median rate, the command held
(ZOH, as the autopilot holds it) and the roll linearly interpolated. Logging dropouts and topic gaps are
reported; a gap longer than :data:`MAX_GAP_S` (and three steps) inside a given span is an error (never
bridged), as in the CSV loader.
Armed spans come from ``vehicle_status.arming_state`` (2 = armed) or ``actuator_armed.armed``: while
disarmed the command does not reach the motors, so a span that is not armed throughout is refused.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.errors import LogError
from cwstab.fileio import sha256_file
from cwstab.logs import RollLog
from cwstab.ulog.summary import ARMING_STATE_ARMED as ARMING_STATE_ARMED
from cwstab.ulog.summary import CORRUPT as CORRUPT  # the summary, re-exported: one import path
from cwstab.ulog.summary import TopicInfo as TopicInfo
from cwstab.ulog.summary import UlogSummary as UlogSummary
from cwstab.ulog.summary import _armed_mask, _spans, _summary_of
from cwstab.ulog.summary import _open as _open  # noise_logs reads the gyro topics with them
from cwstab.ulog.summary import _secs as _secs
from cwstab.ulog.summary import summarize as summarize
from cwstab.ulog.summary import summary_lines as summary_lines
from cwstab.validate import FloatArray, check_scalar

ROLL_DEFAULT = "vehicle_attitude"
TORQUE_DEFAULTS = ("vehicle_torque_setpoint.xyz[0]", "actuator_controls_0.control[0]")
"""Roll-torque fields tried in this order when ``--torque`` is not given."""
MAX_GAP_S = 0.05
"""A topic gap longer than this (and than three of its median steps) inside the span is an error, s."""
GAP_RULE = f"no topic gap > {1e3 * MAX_GAP_S:.0f} ms or 3 median steps"
NORMALISED = "normalised command (the torque field as logged, PX4: -1..1)"
"""``[source] torque_unit`` of a ULog read without ``--torque-scale`` (model.toml's header keys on "normalised")."""
NORMALISED_UNITS = "J in u·s²/rad, K in u/rad, B in u·s/rad, u = one unit of the normalised command"
_SI_TO_NORMALISED = {"kg·m²": "u·s²/rad", "N·m/rad": "u/rad", "N·m·s/rad": "u·s/rad", "N·m": "u"}


def is_normalised(sources: Mapping[str, Mapping[str, object]]) -> bool:
    """True when any log's ``[source]`` says its torque is the normalised command (no ``--torque-scale``)."""
    return any(s.get("torque_unit") == NORMALISED for s in sources.values())


def normalised_unit(unit: str) -> str:
    """The unit of a parameter identified from a normalised torque (``kg·m²`` → ``u·s²/rad``, ``s`` stays)."""
    return _SI_TO_NORMALISED.get(unit, unit)


_SIGNAL = re.compile(r"^(?P<topic>[A-Za-z0-9_]+)(?::(?P<multi>\d+))?(?:\.(?P<field>.+))?$")


def _dataset(ulog: Any, path: Path, spec: str, what: str) -> tuple[Any, str | None]:
    m = _SIGNAL.match(spec.strip())
    if m is None:
        raise LogError(f"{path}: --{what} {spec!r}: expected TOPIC, TOPIC.FIELD or TOPIC:INSTANCE.FIELD")
    topic, multi, fld = m["topic"], int(m["multi"] or 0), m["field"]
    ds = next((d for d in ulog.data_list if d.name == topic and d.multi_id == multi), None)
    if ds is None:
        found = ", ".join(sorted({d.name for d in ulog.data_list}))
        raise LogError(f"{path}: --{what}: topic {topic!r} (instance {multi}) is not in the log (found: {found})")
    if fld is not None and fld not in ds.data:
        raise LogError(f"{path}: --{what}: topic {topic!r} has no field {fld!r} (fields: {', '.join(ds.data)})")
    return ds, fld


def quaternion_roll(q0: FloatArray, q1: FloatArray, q2: FloatArray, q3: FloatArray) -> FloatArray:
    """Roll angle (rad) of PX4's Hamilton quaternion ``q = (w, x, y, z)``, body FRD to NED: ZYX Euler φ."""
    return np.asarray(np.arctan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2)), dtype=float)


def _roll_signal(ulog: Any, path: Path, spec: str) -> tuple[FloatArray, FloatArray, str]:
    ds, fld = _dataset(ulog, path, spec, "roll")
    t = _secs(ulog, ds.data["timestamp"])
    if fld is None:
        if not all(f"q[{i}]" in ds.data for i in range(4)):
            raise LogError(f"{path}: --roll {spec!r}: the topic has no quaternion q[0..3]; name a field (TOPIC.FIELD)")
        q = [np.asarray(ds.data[f"q[{i}]"], dtype=float) for i in range(4)]
        return t, quaternion_roll(*q), f"{ds.name}.q → roll"
    return t, np.asarray(ds.data[fld], dtype=float), f"{ds.name}.{fld}"


def _torque_signal(ulog: Any, path: Path, spec: str | None) -> tuple[FloatArray, FloatArray, str]:
    specs: Sequence[str] = (spec,) if spec else TORQUE_DEFAULTS
    for s in specs:
        m = _SIGNAL.match(s)
        if spec is None and (m is None or not any(d.name == m["topic"] for d in ulog.data_list)):
            continue
        ds, fld = _dataset(ulog, path, s, "torque")
        if fld is None:
            raise LogError(f"{path}: --torque {s!r}: name the field, e.g. {TORQUE_DEFAULTS[1]}")
        return _secs(ulog, ds.data["timestamp"]), np.asarray(ds.data[fld], dtype=float), f"{ds.name}.{fld}"
    raise LogError(f"{path}: no roll-torque topic ({' or '.join(TORQUE_DEFAULTS)}); give --torque TOPIC.FIELD")


def _gaps(t: FloatArray, lo: float, hi: float) -> list[tuple[float, float]]:
    inside = t[(t >= lo) & (t <= hi)]
    if inside.size < 2:
        return []
    dt = np.diff(inside)
    med = float(np.median(dt))
    big = np.flatnonzero(dt > max(3.0 * med, MAX_GAP_S))
    return [(float(inside[i]), float(dt[i])) for i in big]


@dataclass(frozen=True)
class UlogOptions:
    """Which signals of a ULog to use (the CLI's ``--roll --torque --torque-scale --from --to``)."""

    roll: str = ROLL_DEFAULT
    torque: str | None = None
    torque_scale: float | None = None
    t_from: float | None = None
    t_to: float | None = None


def is_ulog(path: Path | str) -> bool:
    """True for a ``.ulg`` path (or a file starting with the ULog magic bytes)."""
    p = Path(path)
    if p.suffix.lower() == ".ulg":
        return True
    try:
        with p.open("rb") as fh:
            return fh.read(7) == b"ULog\x01\x12\x35"
    except OSError:
        return False


def load_ulog(
    path: Path | str,
    *,
    roll: str = ROLL_DEFAULT,
    torque: str | None = None,
    torque_scale: float | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
    require_armed: bool = True,
) -> RollLog:
    """A :class:`RollLog` from a PX4 ULog, aligned on the torque topic's clock.

    Parameters
    ----------
    path : path-like
        ``.ulg`` file.
    roll : str
        ``TOPIC`` with a quaternion ``q[0..3]`` (roll computed from it) or ``TOPIC.FIELD`` in rad.
    torque : str, optional
        ``TOPIC.FIELD`` of the roll-torque command (default: the first of :data:`TORQUE_DEFAULTS` present).
    torque_scale : float, optional
        N·m per unit of the torque field (PX4's are normalised to ±1). Without it the torque is kept as
        logged and the model is in normalised units (:data:`NORMALISED_UNITS`; a note says so).
    t_from, t_to : float, optional
        Span, s from the log start. Either given: that span, and a gap or (``require_armed``) a disarmed
        sample inside it is an error. Neither: :func:`choose_span` picks the longest armed span without a
        topic gap and a note says which and why.
    require_armed : bool
        Refuse a span that is not armed throughout (``cwstab convert`` passes False and writes an armed column).

    Raises
    ------
    LogError
        Unreadable file, missing topic/field, bad scale, empty or disarmed span, a gap inside a given span.
    """
    path = Path(path)
    if torque_scale is not None and not (math.isfinite(torque_scale) and torque_scale > 0):
        raise LogError(f"{path}: --torque-scale: expected a finite number > 0 N·m per unit, got {torque_scale!r}")
    for opt, bound in (("--from", t_from), ("--to", t_to)):  # NaN compares False: the bound would be dropped
        if bound is not None:
            check_scalar(opt, bound, error=LogError)
    if t_from is not None and t_to is not None and not t_to > t_from:
        raise LogError(f"{path}: --from/--to: expected --to > --from, got {t_from:g} and {t_to:g} s")
    ulog = _open(path)
    summary = _summary_of(ulog, path)
    try:
        tr, theta, roll_name = _roll_signal(ulog, path, roll)
        tu, u, torque_name = _torque_signal(ulog, path, torque)
    except CORRUPT as exc:
        raise LogError(f"{path}: corrupt PX4 ULog ({type(exc).__name__}: {exc})") from None
    for name, t, v in ((roll_name, tr, theta), (torque_name, tu, u)):
        if t.size < 2 or not (np.all(np.isfinite(t)) and np.all(np.diff(t) >= 0)):
            raise LogError(f"{path}: {name}: timestamps missing, not finite or going backwards (corrupt log?)")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise LogError(f"{path}: {name}: sample {int(bad[0])} at {t[bad[0]]:.3f} s is not finite")
    explicit = t_from is not None or t_to is not None
    lo = max(tr[0], tu[0], t_from if t_from is not None else -math.inf)
    hi = min(tr[-1], tu[-1], t_to if t_to is not None else math.inf)
    if not hi > lo:
        raise LogError(
            f"{path}: --from/--to: no time where both {roll_name} ({tr[0]:.3g}–{tr[-1]:.3g} s) and {torque_name} "
            f"({tu[0]:.3g}–{tu[-1]:.3g} s) are logged"
        )
    signals = ((roll_name, tr), (torque_name, tu))
    if require_armed and summary.armed_source and not _armed_mask(summary, tu[(tu >= lo) & (tu <= hi)]).any():
        raise LogError(
            f"{path}: disarmed throughout {lo:.3g}–{hi:.3g} s ({summary.armed_source}): the commanded torque "
            "never reaches the motors, so there is no motor excitation to identify from"
            + (f"; armed spans: {_spans(summary.armed_spans)}" if summary.armed_spans else "")
        )
    if explicit:
        choice = f"--from/--to: {lo:.3f}–{hi:.3f} s as given"
    else:
        lo, hi, choice = choose_span(path, summary, signals, lo, hi)
    sel = tu[(tu >= lo) & (tu <= hi)]
    if sel.size < 3:
        raise LogError(f"{path}: {lo:.3g}–{hi:.3g} s holds {sel.size} samples of {torque_name}")
    Ts = float(np.median(np.diff(sel)))
    notes: list[str] = [f"{path}: span {choice}"] if not explicit else []
    n = math.floor((hi - lo) / Ts + 1e-9) + 1
    grid = lo + Ts * np.arange(n)
    # the command published at t acts from t; ULog stamps are whole µs, so half a µs absorbs the grid's rounding
    k = np.clip(np.searchsorted(tu, grid + 5e-7, side="right") - 1, 0, tu.size - 1)
    scale = 1.0 if torque_scale is None else float(torque_scale)
    tau = scale * u[k]
    th = np.interp(grid, tr, theta)
    armed = _armed_mask(summary, grid)
    if summary.armed_source and not armed.any() and (require_armed or summary.armed_spans):
        raise LogError(
            f"{path}: disarmed throughout {lo:.3g}–{hi:.3g} s ({summary.armed_source}): the commanded torque "
            "never reaches the motors; choose --from/--to inside an armed span: "
            f"{_spans(summary.armed_spans)}"
        )
    if require_armed and summary.armed_source and not armed.all():
        i = int(np.flatnonzero(~armed)[0])
        raise LogError(
            f"{path}: disarmed at {grid[i]:.3f} s inside {lo:.3g}–{hi:.3g} s ({summary.armed_source}); choose "
            f"--from/--to inside an armed span: {_spans(summary.armed_spans)}"
        )
    sensors, _gyro_names = _gyro_channels(ulog, grid, Ts)
    sensors = {"imu0.angle": th, **sensors}
    drops = [(t0, d) for t0, d in summary.dropouts if lo <= t0 <= hi]
    gaps = [(name, g) for name, t in ((roll_name, tr), (torque_name, tu)) for g in _gaps(t, lo, hi)]
    if gaps:
        name, (t0, d) = gaps[0]
        raise LogError(
            f"{path}: {name}: gap of {1e3 * d:.0f} ms at {t0:.3f} s inside {lo:.3g}–{hi:.3g} s (never bridged); "
            f"choose --from/--to around it ({len(drops)} logging dropouts in the span)"
        )
    if drops:
        notes.append(
            f"{path}: {len(drops)} logging dropouts in {lo:.3g}–{hi:.3g} s (longest "
            f"{1e3 * max(d for _, d in drops):.0f} ms), shorter than three samples: the command is held and the "
            "roll interpolated across them"
        )
    if not summary.armed_source:
        notes.append(f"{path}: no vehicle_status / actuator_armed topic: armed state unknown")
    if getattr(ulog, "cwstab_corrupt", False):
        notes.append(f"{path}: pyulog reports file corruption (it skipped damaged messages)")
    if torque_scale is None:
        hint = torque_scale_hint(summary.parameters)
        notes.append(
            f"{path}: no --torque-scale: {torque_name} is used as logged, so J, K, B are per unit of the "
            f"normalised command ({NORMALISED_UNITS}), not N·m"
            + (f"; {hint}" if hint else "; give --torque-scale N·m per unit for a physical model (docs/identify.md)")
        )
    source: dict[str, object] = {
        "format": "PX4 ULog",
        "roll_signal": roll_name,
        "torque_signal": torque_name,
        **(
            {"torque_scale_Nm": float(torque_scale), "torque_unit": "N·m"}
            if torque_scale is not None
            else {"torque_unit": NORMALISED, "parameter_units": NORMALISED_UNITS}
        ),
        "span_s": [float(lo), float(grid[-1])],
        "span_choice": choice,
        "clock": f"{torque_name} timestamps, uniform grid at {1.0 / Ts:.4g} Hz",
        "armed_spans_s": [list(s) for s in summary.armed_spans],
        "dropouts_s": [list(d) for d in summary.dropouts],
        **{f"hw_{k}": v for k, v in summary.hardware.items()},
        "parameter_count": len(summary.parameters),
        "parameters_sha256": hashlib.sha256(repr(sorted(summary.parameters.items())).encode()).hexdigest(),
        "parameters": summary.parameters,
    }
    return RollLog(
        path=str(path),
        t=grid,
        theta=th,
        tau_m=tau,
        tau_d=np.zeros(n),
        Ts=Ts,
        sha256=sha256_file(path),
        notes=tuple(notes),
        roll_column=roll_name,
        roll_unit="rad",
        source=source,
        armed=armed,
        sensors=sensors,
    )


GYRO_MAX_GAP = 3.0
"""A gyro topic is read only when no step between its samples in the span exceeds this many grid steps."""


def _gyro_channels(ulog: Any, grid: FloatArray, Ts: float) -> tuple[dict[str, FloatArray], list[str]]:
    """The roll-rate channels of the ULog on ``grid`` (s), rad/s: ``imu0.rate``, ``imu1.rate``.

    Each ``sensor_gyro`` instance 0 and 1 (``x``, body roll) that covers the grid densely
    (:data:`GYRO_MAX_GAP`) is one IMU; without one, ``vehicle_angular_velocity.xyz[0]`` is imu0's rate.
    Linear interpolation onto the grid.
    """
    out: dict[str, FloatArray] = {}
    names: list[str] = []

    def covered(t: FloatArray) -> bool:
        inside = t[(t >= grid[0] - GYRO_MAX_GAP * Ts) & (t <= grid[-1] + GYRO_MAX_GAP * Ts)]
        if inside.size < 2 or inside[0] > grid[0] + GYRO_MAX_GAP * Ts or inside[-1] < grid[-1] - GYRO_MAX_GAP * Ts:
            return False
        return bool(np.max(np.diff(inside)) <= GYRO_MAX_GAP * Ts)

    for d in ulog.data_list:
        if d.name == "sensor_gyro" and d.multi_id in (0, 1) and "x" in d.data:
            t = _secs(ulog, d.data["timestamp"])
            v = np.asarray(d.data["x"], dtype=float)
            if covered(t) and np.all(np.isfinite(v)):
                out[f"imu{d.multi_id}.rate"] = np.interp(grid, t, v)
                names.append(f"sensor_gyro:{d.multi_id}.x")
    if "imu0.rate" not in out:
        for d in ulog.data_list:
            if d.name == "vehicle_angular_velocity" and d.multi_id == 0 and "xyz[0]" in d.data:
                t = _secs(ulog, d.data["timestamp"])
                v = np.asarray(d.data["xyz[0]"], dtype=float)
                if covered(t) and np.all(np.isfinite(v)):
                    out["imu0.rate"] = np.interp(grid, t, v)
                    names.append("vehicle_angular_velocity.xyz[0]")
    return out, names


def choose_span(
    path: Path, summary: UlogSummary, signals: Sequence[tuple[str, FloatArray]], lo: float, hi: float
) -> tuple[float, float, str]:
    """The longest usable span of ``lo``–``hi`` s: armed (when the log was ever armed) and without topic gaps.

    A gap is what :func:`_gaps` reports (longer than :data:`MAX_GAP_S` and three median steps of its topic);
    the span between gaps is re-checked with its own median step until no gap is left.

    Returns
    -------
    lo, hi : float
        The chosen span, s from the log start.
    why : str
        Which span and why (written to the notes and to ``[source] span_choice``).
    """
    armed = summary.armed_spans if summary.armed_source and summary.armed_spans else ((lo, hi),)
    left_out: list[str] = []
    if summary.armed_source and not summary.armed_spans:
        left_out.append("never armed: span chosen without arming")
    pieces = [(max(a, lo), min(b, hi)) for a, b in armed if min(b, hi) > max(a, lo)]
    for (_a, b), (c, _) in zip(pieces, [*pieces[1:], (hi, hi)], strict=True):
        if c > b + 1e-9:
            left_out.append(f"disarmed {b:.3f}–{c:.3f} s")
    if pieces and pieces[0][0] > lo + 1e-9:
        left_out.insert(0, f"disarmed {lo:.3f}–{pieces[0][0]:.3f} s")
    for _ in range(6):  # a piece's own median step may reveal a gap the wider median hid
        split: list[tuple[float, float]] = []
        for a, b in pieces:
            cuts = sorted((t0, t0 + d, name) for name, t in signals for t0, d in _gaps(t, a, b))
            start = a
            for t0, t1, name in cuts:
                left_out.append(f"{name} gap of {1e3 * (t1 - t0):.0f} ms at {t0:.3f} s")
                if t0 > start:
                    split.append((start, t0))
                start = max(start, t1)
            if b > start:
                split.append((start, b))
        if split == pieces:
            break
        pieces = split
    usable = [(a, b) for a, b in pieces if all(np.count_nonzero((t >= a) & (t <= b)) >= 3 for _, t in signals)]
    if not usable:
        raise LogError(
            f"{path}: no usable span ({'armed, ' if summary.armed_spans else ''}{GAP_RULE}, 3 samples of each "
            f"topic) in {lo:.3g}–{hi:.3g} s: {'; '.join(dict.fromkeys(left_out)) or 'too few samples'}"
        )
    a, b = max(usable, key=lambda p: p[1] - p[0])
    skipped = list(dict.fromkeys(left_out))
    more = f" and {len(skipped) - 3} more" if len(skipped) > 3 else ""
    why = (
        f"{a:.3f}–{b:.3f} s chosen ({b - a:.3g} s of {hi - lo:.3g} s): the longest of {len(usable)} usable spans "
        f"({'armed, ' if summary.armed_spans else ''}{GAP_RULE}); --from/--to override"
        + (f"; left out: {', '.join(skipped[:3])}{more}" if skipped else "")
    )
    return a, b, why


def torque_scale_hint(params: dict[str, float]) -> str:
    """An estimate of the roll torque per unit of normalised command from logged ``CA_ROTOR*`` parameters.

    For rotors with thrust coefficient ``CA_ROTORi_CT`` (N at full command) at lateral arm ``CA_ROTORi_PY`` (m),
    the largest roll torque is one side at full thrust and the other at none, ``Σ_{PY>0} CT·PY`` (N·m). PX4's
    allocation maps its normalised roll command of 1 to roughly that; treat it as an estimate to confirm.
    Empty when the parameters are not logged (older PX4).
    """
    count = int(params.get("CA_ROTOR_COUNT", 0))
    rotors = [(params.get(f"CA_ROTOR{i}_CT"), params.get(f"CA_ROTOR{i}_PY")) for i in range(count)]
    if not rotors or any(ct is None or py is None for ct, py in rotors):
        return ""
    side = sum(float(ct) * float(py) for ct, py in rotors if ct is not None and py is not None and py > 0)
    if not (math.isfinite(side) and side > 0):
        return ""
    return (
        f"the logged CA_ROTOR*_CT/_PY ({count} rotors) give at most {side:.3g} N·m of roll torque "
        f"(one side at full thrust): try --torque-scale {side:.3g} and confirm it (docs/identify.md)"
    )
