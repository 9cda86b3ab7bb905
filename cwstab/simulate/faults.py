"""Sensor faults as data: what goes wrong on the roll-measurement channel of a scenario.

A scenario may carry a ``[scenarios.NAME.sensor]`` table; each key is one fault kind with
parallel arrays (one entry per fault event)::

    [scenarios.step_15lb_faults.sensor]
    nan_bursts = { times_s = [12.0], durations_s = [1.0] }        # the reading is NaN
    dropouts   = { times_s = [30.0], durations_s = [0.5] }        # the last delivered value repeats
    spikes     = { times_s = [20.0], values_rad = [1e30] }        # added to one sample (durations_s optional)
    stuck      = { times_s = [40.0], durations_s = [2.0], values_rad = [0.1] }  # held at a value
    bias_steps = { times_s = [45.0], values_rad = [0.01] }        # added from the time on (durations_s optional)

A sample k at t_k is affected by an event when ``start <= t_k < start + duration``; a duration of 0
(the spikes' default) means the one sample at or right after ``start``. ``stuck`` without
``values_rad`` (or with NaN) holds the value delivered just before the fault. Values may be any
float, NaN and ±inf included (a fault is not a setting: it is meant to be nonsense).

Order on one sample (overlapping faults): bias, then spike (both added), then stuck, dropout and
NaN (each replacing the reading; the later one in this list wins). :class:`FaultChannel` applies
the faults sample by sample to the noisy reading the plant returns, in
:func:`cwstab.simulate.closed_loop.simulate`, before the controller sees it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from cwstab.errors import ConfigError
from cwstab.validate import FloatArray, check_array

FAULT_KINDS = ("nan_bursts", "dropouts", "spikes", "stuck", "bias_steps")
"""The keys a ``[scenarios.NAME.sensor]`` table may hold."""
_KEYS = {
    "nan_bursts": ({"times_s", "durations_s"}, set()),
    "dropouts": ({"times_s", "durations_s"}, set()),
    "spikes": ({"times_s", "values_rad"}, {"durations_s"}),
    "stuck": ({"times_s", "durations_s"}, {"values_rad"}),
    "bias_steps": ({"times_s", "values_rad"}, {"durations_s"}),
}
_NONE, _STUCK, _DROP, _NAN = 0, 1, 2, 3
MAX_FAULT_TIME_S = 1e7
"""Largest fault time or duration accepted, s (about four months of flight)."""


@dataclass(frozen=True)
class SensorFault:
    """One fault event on the roll reading.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    start_s : float
        Start time, s.
    duration_s : float
        Length, s (0: one sample; inf: to the end of the run).
    value_rad : float
        Spike or bias added / stuck value, rad (NaN for a stuck fault: the last delivered value).
    """

    kind: str
    start_s: float
    duration_s: float
    value_rad: float = math.nan


@dataclass(frozen=True)
class SensorFaults:
    """The faults of one scenario (empty = a healthy sensor)."""

    events: tuple[SensorFault, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.events)

    def masks(self, t: FloatArray) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray]:
        """Per-sample ``(bias, spike, mode, stuck value)`` for sample times ``t`` (s)."""
        n = t.size
        bias = np.zeros(n)
        spike = np.zeros(n)
        mode = np.zeros(n, dtype=np.int8)
        stuck = np.full(n, math.nan)
        eps = 1e-9 * max(1.0, float(t[-1]) if n else 1.0)
        for ev in self.events:
            if ev.duration_s > 0.0:
                idx = np.flatnonzero((t >= ev.start_s - eps) & (t < ev.start_s + ev.duration_s - eps))
            else:
                first = int(np.searchsorted(t, ev.start_s - eps))
                idx = np.arange(first, min(first + 1, n))
            if ev.kind == "bias_steps":
                bias[idx] += ev.value_rad
            elif ev.kind == "spikes":
                spike[idx] += ev.value_rad
            elif ev.kind == "stuck":
                mode[idx] = np.maximum(mode[idx], _STUCK)
                stuck[idx] = ev.value_rad
            elif ev.kind == "dropouts":
                mode[idx] = np.maximum(mode[idx], _DROP)
            else:
                mode[idx] = _NAN
        return bias, spike, mode, stuck


class FaultChannel:
    """Apply :class:`SensorFaults` to the readings of one run, sample by sample.

    Parameters
    ----------
    faults : SensorFaults
        The events.
    t : array
        The run's sample times, s.
    """

    def __init__(self, faults: SensorFaults, t: FloatArray) -> None:
        bias, spike, mode, stuck = faults.masks(np.asarray(t, dtype=float))
        self._bias: list[float] = bias.tolist()
        self._spike: list[float] = spike.tolist()
        self._mode: list[int] = mode.tolist()
        self._stuck: list[float] = stuck.tolist()
        self._last = 0.0
        self._held = math.nan
        self.corrupted = int(np.count_nonzero((bias != 0.0) | (spike != 0.0) | (mode != _NONE)))
        """Samples a fault touches."""

    def __call__(self, k: int, y: float) -> float:
        """The reading the controller receives at sample ``k`` for the plant's reading ``y`` (rad)."""
        out = float(y) + self._bias[k]
        s = self._spike[k]
        if s != 0.0:
            out = out + s
        m = self._mode[k]
        if m == _NONE:
            self._held = math.nan
        elif m == _STUCK:
            v = self._stuck[k]
            if math.isnan(v):
                if math.isnan(self._held):
                    self._held = self._last
                v = self._held
            out = float(v)
        elif m == _DROP:
            out = self._last
        else:
            out = math.nan
        self._last = out
        return out


def _times(p: str, value: Any, n: int | None = None, *, positive: bool = False, inf_ok: bool = False) -> FloatArray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{p}: expected a list of numbers, got {value!r}") from None
    if arr.ndim != 1 or (n is not None and arr.size != n):
        want = f"{n} values (one per time)" if n is not None else "a list of numbers"
        raise ConfigError(f"{p}: expected {want}, got {value!r}")
    bad = (
        np.isnan(arr)
        | (arr < 0)
        | (np.isinf(arr) if not inf_ok else False)
        | (np.isfinite(arr) & (arr > MAX_FAULT_TIME_S))
    )
    if positive:
        bad |= arr <= 0
    if np.any(bad):
        lim = "> 0" if positive else ">= 0"
        raise ConfigError(
            f"{p}: expected times {lim} and <= {MAX_FAULT_TIME_S:g} s{' (or inf)' if inf_ok else ''}, got {value!r}"
        )
    return arr


def faults_from_mapping(prefix: str, table: Any) -> SensorFaults:
    """Build the faults of a ``[scenarios.NAME.sensor]`` table; errors name the key.

    Raises
    ------
    ConfigError
        Unknown kind or key, a missing key, arrays of different lengths, negative times.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{prefix}: expected a table of fault kinds ({', '.join(FAULT_KINDS)})")
    events: list[SensorFault] = []
    for kind, spec in table.items():
        p = f"{prefix}.{kind}"
        if kind not in _KEYS:
            raise ConfigError(f"{p}: unknown fault kind (expected one of {', '.join(FAULT_KINDS)})")
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{p}: expected a table with {', '.join(sorted(_KEYS[kind][0]))}")
        required, optional = _KEYS[kind]
        for key in spec:
            if key not in required | optional:
                raise ConfigError(f"{p}.{key}: unknown key (expected {', '.join(sorted(required | optional))})")
        for key in sorted(required):
            if key not in spec:
                raise ConfigError(f"{p}.{key}: missing (required for {kind})")
        starts = _times(f"{p}.times_s", spec["times_s"])
        n = starts.size
        default_dur = math.inf if kind == "bias_steps" else 0.0
        durs = (
            _times(f"{p}.durations_s", spec["durations_s"], n, positive=kind != "spikes", inf_ok=True)
            if "durations_s" in spec
            else np.full(n, default_dur)
        )
        if "values_rad" in spec:
            try:
                vals = np.array(spec["values_rad"], dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(f"{p}.values_rad: expected a list of numbers, got {spec['values_rad']!r}") from None
            if vals.ndim != 1 or vals.size != n:
                raise ConfigError(f"{p}.values_rad: expected {n} values (one per time), got {spec['values_rad']!r}")
        else:
            vals = np.full(n, math.nan)
        check_array(f"{p}.times_s", starts, (n,))
        events += [SensorFault(kind, float(s), float(d), float(v)) for s, d, v in zip(starts, durs, vals, strict=True)]
    return SensorFaults(tuple(events))
