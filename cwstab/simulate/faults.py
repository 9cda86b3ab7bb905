"""Sensor faults as data: what goes wrong on the IMU channels of a scenario.

A scenario may carry a ``[scenarios.NAME.sensor]`` table; each key is one fault kind with
parallel arrays (one entry per fault event)::

    [scenarios.step_15lb_faults.sensor]
    nan_bursts = { times_s = [12.0], durations_s = [1.0] }        # the reading is NaN
    dropouts   = { times_s = [30.0], durations_s = [0.5] }        # the last delivered value repeats
    spikes     = { times_s = [20.0], values_rad = [1e30] }        # added to one sample (durations_s optional)
    stuck      = { times_s = [40.0], durations_s = [2.0], values_rad = [0.1] }  # held at a value
    bias_steps = { times_s = [45.0], values_rad = [0.01] }        # added from the time on (durations_s optional)
    drifts     = { times_s = [50.0], rates_per_s = [0.0087] }     # rate·(t − start) added (durations_s optional)

Which channel: every kind also takes ``imu`` (an IMU index of ``[sensors]``) and ``channel`` (``"angle"`` or
``"rate"``), each one value for every event or a list with one per time. Without them a fault acts on the
control IMU's angle (the first IMU with an angle channel: today's single reading, so a table written before
these keys means what it meant). The values are in the channel's unit: rad for an angle, rad/s for a rate
(``values_rad`` of a gyro bias step is rad/s; ``rates_per_s`` is rad/s on an angle, rad/s² on a rate). An IMU
the run does not declare, or a channel it does not measure, is a one-line error when the run starts
(:meth:`SensorFaults.check`).

A sample k at t_k is affected by an event when ``start <= t_k < start + duration``; a duration of 0
(the spikes' default) means the one sample at or right after ``start``. ``stuck`` without
``values_rad`` (or with NaN) holds the value delivered just before the fault. Values may be any
float, NaN and ±inf included (a fault is not a setting: it is meant to be nonsense).

Order on one sample (overlapping faults): bias and drift, then spike (all added), then stuck, dropout and
NaN (each replacing the reading; the later one in this list wins). :class:`FaultChannel` applies
the faults of one channel (:meth:`SensorFaults.select`) sample by sample to its noisy samples, in
:func:`cwstab.simulate.closed_loop.simulate`, before the controller sees them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from cwstab.errors import ConfigError
from cwstab.validate import FloatArray, check_array

FAULT_KINDS = ("nan_bursts", "dropouts", "spikes", "stuck", "bias_steps", "drifts")
"""The keys a ``[scenarios.NAME.sensor]`` table may hold."""
_KEYS = {
    "nan_bursts": ({"times_s", "durations_s"}, set()),
    "dropouts": ({"times_s", "durations_s"}, set()),
    "spikes": ({"times_s", "values_rad"}, {"durations_s"}),
    "stuck": ({"times_s", "durations_s"}, {"values_rad"}),
    "bias_steps": ({"times_s", "values_rad"}, {"durations_s"}),
    "drifts": ({"times_s", "rates_per_s"}, {"durations_s"}),
}
_WHERE = {"imu", "channel"}
"""Optional keys of every kind: which IMU and channel the events act on."""
FAULT_CHANNELS = ("angle", "rate")
"""The channels a fault may name."""
MAX_FAULT_IMU = 1
"""Largest IMU index a fault may name (``[sensors]`` declares at most two IMUs)."""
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
        Spike or bias added / stuck value, rad or rad/s (NaN for a stuck fault: the last delivered value); a
        drift's rate, rad/s or rad/s².
    imu : int or None
        The IMU (``[sensors]`` index); None: the control IMU (the first with an angle).
    channel : str
        ``"angle"`` or ``"rate"``.
    where : str
        The table key the event came from (error messages), e.g. ``scenarios.x.sensor.stuck``.
    """

    kind: str
    start_s: float
    duration_s: float
    value_rad: float = math.nan
    imu: int | None = None
    channel: str = "angle"
    where: str = field(default="", compare=False)


@dataclass(frozen=True)
class SensorFaults:
    """The faults of one scenario (empty = a healthy sensor)."""

    events: tuple[SensorFault, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.events)

    def select(self, imu: int, channel: str, control_imu: int) -> SensorFaults:
        """The events acting on ``channel`` of IMU ``imu`` (an event without ``imu``: the ``control_imu``'s)."""
        return SensorFaults(
            tuple(
                ev for ev in self.events if ev.channel == channel and (control_imu if ev.imu is None else ev.imu) == imu
            )
        )

    def check(self, declared: Mapping[int, tuple[str, ...]], control_imu: int) -> None:
        """Refuse an event on an IMU or channel the run does not have (``declared``: IMU index → its channels;
        ``control_imu``: the IMU of an event without ``imu``).

        Raises
        ------
        ConfigError
            Naming the event's table key (``scenarios.NAME.sensor.KIND.imu`` / ``.channel``).
        """
        for ev in self.events:
            if ev.imu is not None and ev.imu not in declared:
                n = len(declared)
                raise ConfigError(
                    f"{ev.where}.imu: expected an IMU the config declares (0 … {n - 1}: {n} in [sensors]), got {ev.imu}"
                )
            imu = control_imu if ev.imu is None else ev.imu
            chans = declared[imu]
            if ev.channel not in chans:
                raise ConfigError(
                    f"{ev.where}.channel: IMU {imu} measures {', '.join(chans)} ([sensors]), got {ev.channel!r}"
                )

    def touched(self, t: FloatArray) -> int:
        """Samples of times ``t`` (s) at which an event acts on some channel."""
        hit = np.zeros(t.size, dtype=bool)
        for key in {(ev.imu, ev.channel) for ev in self.events}:
            one = SensorFaults(tuple(ev for ev in self.events if (ev.imu, ev.channel) == key))
            bias, spike, mode, _ = one.masks(t)
            hit |= (bias != 0.0) | (spike != 0.0) | (mode != _NONE)
        return int(np.count_nonzero(hit))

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
            elif ev.kind == "drifts":
                bias[idx] += ev.value_rad * np.maximum(t[idx] - ev.start_s, 0.0)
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
    """Apply :class:`SensorFaults` to the readings of one run, or of N rows at once, sample by sample.

    The same events act on every row (a scenario's faults); each row keeps its own last delivered and held
    values. :meth:`__call__` takes one reading (a float: the single run) or one per row (an (N,) array: the
    batched engine), with the same arithmetic in the same order, so a row equals a single run bit for bit.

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
        self._last: Any = 0.0
        self._held: Any = math.nan
        self.corrupted = int(np.count_nonzero((bias != 0.0) | (spike != 0.0) | (mode != _NONE)))
        """Samples a fault touches."""

    @overload
    def __call__(self, k: int, y: float) -> float: ...
    @overload
    def __call__(self, k: int, y: FloatArray) -> FloatArray: ...
    def __call__(self, k: int, y: Any) -> Any:
        """The reading the controller receives at sample ``k`` for the plant's reading ``y`` (rad or rad/s): a
        float for a float, an (N,) array (a new one) for one reading per row."""
        rows = isinstance(y, np.ndarray)
        out = (y if rows else float(y)) + self._bias[k]
        s = self._spike[k]
        if s != 0.0:
            out = out + s
        m = self._mode[k]
        if m == _NONE:
            self._held = math.nan
        elif m == _STUCK:
            v = self._stuck[k]
            if math.isnan(v):  # hold the value delivered just before the fault (per row)
                held, last = self._held, self._last
                if rows:
                    self._held = np.where(np.isnan(held), last, held)
                elif math.isnan(held):
                    self._held = last
                out = self._held
            else:
                out = float(v)
        elif m == _DROP:
            out = self._last
        else:
            out = math.nan
        if rows:
            out = np.array(np.broadcast_to(out, y.shape), dtype=float)
        self._last = out
        return out


class BlockFaults:
    """The faults on every channel an estimator reads, at the IMU rate: a block of samples per control period.

    An event without ``imu``/``channel`` acts on the control IMU's angle. A block is ``(ratio, channels)``
    (one run) or ``(ratio, channels, N)`` (N rows of the batched engine; the same events on every row);
    its rows are the IMU samples ``(k−1)·ratio + 1 … k·ratio`` of control sample k (negative ones, before t = 0,
    untouched).

    Parameters
    ----------
    faults : SensorFaults
        The scenario's events.
    control : ResolvedImu-like
        The control IMU (``index``, ``prefix``, ``ratio``): the first with an angle channel.
    names : tuple of str
        The block's columns, ``imu0.angle`` ....
    Ts : float
        Control sample time, s.
    n : int
        Control samples of the run.
    """

    def __init__(self, faults: SensorFaults, control: Any, names: tuple[str, ...], Ts: float, n: int) -> None:
        self.col = names.index(f"{control.prefix}.angle")
        self.r = int(control.ratio)
        t_fast = np.arange((n - 1) * self.r + 1, dtype=float) * (Ts / self.r)
        self.channels: list[tuple[int, FaultChannel]] = []
        for col, name in enumerate(names):
            imu, kind = name.split(".")
            on = faults.select(int(imu[3:]), kind, int(control.index))
            if on:
                self.channels.append((col, FaultChannel(on, t_fast)))

    def __call__(self, k: int, block: Any) -> Any:
        """Corrupt ``block``'s faulted columns in place (their samples in time order); the control angle at t_k
        (a float for one run, (N,) for a batch)."""
        r = self.r
        for col, channel in self.channels:
            for i in range(r):
                j = (k - 1) * r + 1 + i
                if j >= 0:
                    v = block[i, col]
                    block[i, col] = channel(j, v if isinstance(v, np.ndarray) else float(v))
        last = block[r - 1, self.col]
        return last.copy() if isinstance(last, np.ndarray) else float(last)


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


def _imu_index(p: str, v: Any) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_FAULT_IMU:
        raise ConfigError(f"{p}: expected an IMU index 0 … {MAX_FAULT_IMU} (of [sensors]), got {v!r}")
    return int(v)


def _channel(p: str, v: Any) -> str:
    if v not in FAULT_CHANNELS:
        raise ConfigError(f"{p}: expected one of {', '.join(map(repr, FAULT_CHANNELS))}, got {v!r}")
    return str(v)


def _per_event(p: str, value: Any, n: int, one: Any) -> list[Any]:
    """``value`` (one for every event, or a list of n) as n checked values."""
    if isinstance(value, list):
        if len(value) != n:
            raise ConfigError(f"{p}: expected one value or {n} (one per time), got {value!r}")
        return [one(f"{p}[{i}]", v) for i, v in enumerate(value)]
    return [one(p, value)] * n


def faults_from_mapping(prefix: str, table: Any) -> SensorFaults:
    """Build the faults of a ``[scenarios.NAME.sensor]`` table; errors name the key.

    Raises
    ------
    ConfigError
        Unknown kind or key, a missing key, arrays of different lengths, negative times, an IMU index that is
        not 0 or 1, a channel that is not ``angle`` / ``rate``.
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
        optional = optional | _WHERE
        for key in spec:
            if key not in required | optional:
                raise ConfigError(f"{p}.{key}: unknown key (expected {', '.join(sorted(required | optional))})")
        for key in sorted(required):
            if key not in spec:
                raise ConfigError(f"{p}.{key}: missing (required for {kind})")
        starts = _times(f"{p}.times_s", spec["times_s"])
        n = starts.size
        default_dur = math.inf if kind in ("bias_steps", "drifts") else 0.0
        durs = (
            _times(f"{p}.durations_s", spec["durations_s"], n, positive=kind != "spikes", inf_ok=True)
            if "durations_s" in spec
            else np.full(n, default_dur)
        )
        vkey = "rates_per_s" if kind == "drifts" else "values_rad"
        if vkey in spec:
            try:
                vals = np.array(spec[vkey], dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(f"{p}.{vkey}: expected a list of numbers, got {spec[vkey]!r}") from None
            if vals.ndim != 1 or vals.size != n:
                raise ConfigError(f"{p}.{vkey}: expected {n} values (one per time), got {spec[vkey]!r}")
            if kind == "drifts" and not np.all(np.isfinite(vals)):
                raise ConfigError(f"{p}.{vkey}: expected finite rates, got {spec[vkey]!r}")
        else:
            vals = np.full(n, math.nan)
        check_array(f"{p}.times_s", starts, (n,))
        imus = _per_event(f"{p}.imu", spec.get("imu"), n, _imu_index)
        chans = _per_event(f"{p}.channel", spec.get("channel", "angle"), n, _channel)
        events += [
            SensorFault(kind, float(s), float(d), float(v), i, c, p)
            for s, d, v, i, c in zip(starts, durs, vals, imus, chans, strict=True)
        ]
    return SensorFaults(tuple(events))
