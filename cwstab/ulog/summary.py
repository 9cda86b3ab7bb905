"""A PX4 ULog's summary: its topics and rates, hardware, armed spans and dropouts (``cwstab convert`` prints it).

Part of :mod:`cwstab.ulog` (which re-exports :func:`summarize`, :func:`summary_lines`, :class:`UlogSummary`).
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.errors import LogError
from cwstab.validate import FloatArray

ARMING_STATE_ARMED = 2
"""``vehicle_status.arming_state`` of an armed vehicle (PX4)."""

HARDWARE_KEYS = ("sys_name", "ver_hw", "ver_hw_subtype", "ver_sw", "ver_sw_release", "sys_os_name", "sys_uuid")


@dataclass(frozen=True)
class TopicInfo:
    """One logged topic instance: name, multi-instance id, sample count, mean rate (Hz) and fields."""

    name: str
    multi_id: int
    samples: int
    rate_hz: float
    fields: tuple[str, ...]


@dataclass(frozen=True)
class UlogSummary:
    """What a ULog holds (times in s from the log start)."""

    path: str
    duration_s: float
    topics: tuple[TopicInfo, ...]
    armed_spans: tuple[tuple[float, float], ...]
    armed_source: str
    """Topic the armed spans come from (empty when the log has neither)."""
    dropouts: tuple[tuple[float, float], ...]
    """(time s, duration s) of each logging dropout."""
    hardware: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    messages: tuple[str, ...] = ()

    def topic(self, name: str) -> TopicInfo | None:
        """The first instance of topic ``name``, if logged."""
        return next((t for t in self.topics if t.name == name), None)


def _open(path: Path) -> Any:
    from pyulog import ULog

    chatter = io.StringIO()  # pyulog prints its corruption warnings; keep them off the user's terminal
    try:
        with contextlib.redirect_stdout(chatter):
            ulog = ULog(str(path))
    except OSError as exc:
        raise LogError(f"{path}: cannot read ULog ({exc.strerror or exc})") from None
    except Exception as exc:  # pyulog raises its own ULogException and struct/Index errors on corrupt files
        raise LogError(f"{path}: not a valid PX4 ULog file ({type(exc).__name__}: {exc})") from None
    if not ulog.data_list:
        raise LogError(f"{path}: not a valid PX4 ULog file (no logged topics)")
    if "corrupt" in chatter.getvalue():
        ulog.cwstab_corrupt = True
    return ulog


def _secs(ulog: Any, ts: Any) -> FloatArray:
    return np.asarray((np.asarray(ts, dtype=np.float64) - float(ulog.start_timestamp)) * 1e-6, dtype=float)


def _armed(ulog: Any) -> tuple[tuple[tuple[float, float], ...], str]:
    end = (float(ulog.last_timestamp) - float(ulog.start_timestamp)) * 1e-6
    for topic, fld, on in (("vehicle_status", "arming_state", ARMING_STATE_ARMED), ("actuator_armed", "armed", 1)):
        ds = next((d for d in ulog.data_list if d.name == topic and fld in d.data), None)
        if ds is None:
            continue
        t = _secs(ulog, ds.data["timestamp"])
        a = np.asarray(ds.data[fld]) == on
        spans, start = [], None
        for ti, ai in zip(t.tolist(), a.tolist(), strict=True):
            if ai and start is None:
                start = ti
            elif not ai and start is not None:
                spans.append((start, ti))
                start = None
        if start is not None:
            spans.append((start, end))
        spans = [(max(a0, 0.0), b0) for a0, b0 in spans]
        return tuple(spans), f"{topic}.{fld}"
    return (), ""


def summarize(path: Path | str) -> UlogSummary:
    """Topics with rates, armed spans, dropouts, hardware and parameters of a ULog."""
    return _summary_of(_open(Path(path)), Path(path))


CORRUPT = (ValueError, TypeError, IndexError, KeyError, OverflowError, AttributeError)
"""What a damaged ULog's contents raise when read (pyulog parses them leniently)."""


def _summary_of(ulog: Any, path: Path) -> UlogSummary:
    try:
        return _summary_raw(ulog, path)
    except CORRUPT as exc:
        raise LogError(f"{path}: corrupt PX4 ULog ({type(exc).__name__}: {exc})") from None


def _summary_raw(ulog: Any, path: Path) -> UlogSummary:
    topics = []
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        t = np.asarray(d.data["timestamp"], dtype=float)
        span = (t[-1] - t[0]) * 1e-6 if t.size > 1 else 0.0
        rate = (t.size - 1) / span if span > 0 else 0.0
        topics.append(TopicInfo(d.name, int(d.multi_id), int(t.size), float(rate), tuple(d.data.keys())))
    spans, source = _armed(ulog)
    drops = tuple(
        ((float(x.timestamp) - float(ulog.start_timestamp)) * 1e-6, float(x.duration) * 1e-3) for x in ulog.dropouts
    )
    info = {k: str(ulog.msg_info_dict[k]) for k in HARDWARE_KEYS if k in ulog.msg_info_dict}
    params = {str(k): float(v) for k, v in sorted(ulog.initial_parameters.items())}
    return UlogSummary(
        path=str(path),
        duration_s=(float(ulog.last_timestamp) - float(ulog.start_timestamp)) * 1e-6,
        topics=tuple(topics),
        armed_spans=spans,
        armed_source=source,
        dropouts=drops,
        hardware=info,
        parameters=params,
        messages=tuple(m.message for m in ulog.logged_messages),
    )


def _armed_mask(summary: UlogSummary, t: FloatArray) -> np.ndarray:
    if not summary.armed_source:
        return np.ones(t.size, dtype=bool)
    m = np.zeros(t.size, dtype=bool)
    for a, b in summary.armed_spans:
        m |= (t >= a) & (t <= b)
    return m


def _spans(spans: Sequence[tuple[float, float]]) -> str:
    return ", ".join(f"{a:.3f}–{b:.3f} s" for a, b in spans) or "none"


def summary_lines(s: UlogSummary, *, topics: Sequence[str] = ()) -> list[str]:
    """Human-readable lines of a summary (hardware, duration, armed spans, dropouts, selected topic rates)."""
    hw = ", ".join(f"{k} {v}" for k, v in s.hardware.items() if k in ("sys_name", "ver_hw", "sys_os_name"))
    out = [f"{s.path}: {hw}; {s.duration_s:.1f} s, {len(s.topics)} topics, {len(s.parameters)} parameters"]
    out.append(f"armed ({s.armed_source or 'unknown'}): {_spans(s.armed_spans)}")
    drops = ", ".join(f"{t:.3f} s ({1e3 * d:.0f} ms)" for t, d in s.dropouts) or "none"
    out.append(f"logging dropouts: {drops}")
    for t in s.topics:
        if not topics or t.name in topics:
            out.append(f"  {t.name}:{t.multi_id} {t.samples} samples, {t.rate_hz:.1f} Hz")
    return out
