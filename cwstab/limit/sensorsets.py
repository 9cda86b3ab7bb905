"""Sensor sets for the causal limit: which channels a controller may read, and the table of what each buys.

A :class:`SensorSet` is a named tuple of :class:`~cwstab.limit.lifting.Channel`. :func:`named_sets` derives the
comparison list from the config's ``[sensors]`` (:func:`cwstab.config.sensors.resolved_imus`, IMU 0):

* ``angle @ control rate`` — today's (``channels`` None: the very same SOCP, bit for bit);
* ``angle @ IMU rate`` — the same angle σ per sample, ``ratio`` samples per control period;
* ``angle + rate @ control rate`` and ``angle + rate @ IMU rate`` — with the gyro's roll rate;
* ``two IMUs angle + rate`` — both at the IMU rate, when two IMUs are configured or requested.

The gyro's σ: the configured one (per sample at its IMU's rate) when IMU 0 has a rate channel, else
:data:`PX4_GYRO_SIGMA_DEG_S` (measured on ``tests/data/px4/sample.ulg``, docs/identify.md). Either is carried to
another rate as white noise of the same density (σ·√(sample time) constant), so the 10 Hz figure 0.0099 °/s is
0.0313 °/s per sample at 100 Hz (the log's raw 250 Hz σ, 0.032 °/s, is close to it: the PX4 gyro is not white
over 0.1 s, and this keeps its measured 10 Hz figure). Latency: IMU 0's.

:func:`sensor_set_limits` computes the causal limit of every (scenario, set) at one chatter cap;
:func:`sensor_markdown` is its section of ``limit.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from cwstab.config import Settings
from cwstab.config.sensors import ResolvedImu, resolved_imus
from cwstab.errors import ConfigError
from cwstab.limit.causal import DEFAULT_FAST_TAPS, DEFAULT_NOISE_MARGIN, CausalLimit, causal_limit
from cwstab.limit.lifting import Channel
from cwstab.limit.ratios import settle_text
from cwstab.model import RollModel
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import check_scalar

PX4_GYRO_SIGMA_DEG_S = 0.0099
"""The roll gyro's σ of 0.1 s means on the PX4 bench log ``sample.ulg``, °/s (white σ 0.032 °/s at 250 Hz;
``bench/bench_noise.py``, docs/identify.md): the gyro of the named sets when none is configured."""
PX4_GYRO_MEAN_S = 0.1
"""The averaging time of :data:`PX4_GYRO_SIGMA_DEG_S`, s."""
DEFAULT_IMU_RATE_HZ = 100.0
"""The IMU rate of the named sets when IMU 0 is configured at the control rate, Hz."""
BASE = "angle @ control rate"
"""Today's sensor set."""


@dataclass(frozen=True)
class SensorSet:
    """A named set of measured channels (``channels`` None: today's single angle at the control rate)."""

    name: str
    channels: tuple[Channel, ...] | None
    contains: tuple[str, ...] = ()
    """Names of sets whose controllers this one holds too (its limit can only be lower: a start for the search)."""

    def describe(self, Ts: float) -> str:
        """The channels as text (σ per sample, rate), for the table's notes."""
        if self.channels is None:
            return f"imu0.angle at {1.0 / Ts:g} Hz, σ = [noise] imu_sigma_deg (today's SOCP)"
        parts = []
        for c in self.channels:
            unit, f = ("°", "g") if c.kind == "angle" else ("°/s", ".3g")
            lat = f", latency {c.latency_s:g} s" if c.latency_s else ""
            parts.append(f"{c.name} at {c.ratio / Ts:g} Hz, σ {math.degrees(c.sigma):{f}}{unit}{lat}")
        return "; ".join(parts)


def _ratio(rate_hz: float, Ts: float, what: str) -> int:
    r = rate_hz * Ts
    k = round(r)
    if k < 1 or abs(r - k) > 1e-9 * max(1.0, r):
        raise ConfigError(
            f"{what}: expected an integer multiple of the control rate {1.0 / Ts:g} Hz (1/mpc.Ts), got {rate_hz:g} Hz"
        )
    return k


def gyro_sigma(imu: ResolvedImu | None, ratio: int, Ts: float) -> float:
    """The gyro's white σ per sample at ``ratio`` samples per Ts, rad/s (configured, or the PX4 figure)."""
    if imu is not None and "rate" in imu.channels:
        return imu.rate_sigma * math.sqrt(ratio / imu.ratio)
    per = Ts / ratio
    return math.radians(PX4_GYRO_SIGMA_DEG_S) * math.sqrt(PX4_GYRO_MEAN_S / per)


def _imu_channels(imu: ResolvedImu, ratio: int, Ts: float, kinds: Sequence[str], prefix: str) -> list[Channel]:
    out = []
    for k in kinds:
        sig = imu.angle_sigma if k == "angle" else gyro_sigma(imu, ratio, Ts)
        out.append(Channel(f"{prefix}.{k}", k, ratio, sig, imu.latency_s))
    return out


def configured_set(settings: Settings) -> SensorSet:
    """The config's own ``[sensors]``: every channel at its IMU's rate, σ and latency."""
    Ts = settings.mpc.Ts
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    chans = [
        Channel(f"{m.prefix}.{k}", k, m.ratio, m.angle_sigma if k == "angle" else m.rate_sigma, m.latency_s)
        for m in imus
        for k in m.channels
    ]
    return SensorSet("configured", tuple(chans))


def named_sets(settings: Settings, imu_rate_hz: float | None = None, two_imus: bool = False) -> tuple[SensorSet, ...]:
    """The comparison list of the module docstring.

    Parameters
    ----------
    settings : Settings
        ``mpc.Ts``, ``[noise] imu_sigma_deg`` and ``[sensors]``.
    imu_rate_hz : float, optional
        The IMU rate of the "@ IMU rate" sets, Hz (a multiple of 1/Ts; default: IMU 0's when faster than the
        control rate, else :data:`DEFAULT_IMU_RATE_HZ`).
    two_imus : bool
        Add "two IMUs angle + rate" even with one IMU configured (the second a copy of the first).
    """
    Ts = settings.mpc.Ts
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    m0 = imus[0]
    if imu_rate_hz is None:
        rate = m0.rate_hz if m0.ratio > 1 else DEFAULT_IMU_RATE_HZ
        r = _ratio(rate, Ts, "IMU rate")
    else:
        r = _ratio(check_scalar("--imu-rate", imu_rate_hz, low=0.0, low_open=True), Ts, "--imu-rate")
    plain = m0.latency_s == 0.0 and m0.angle_sigma == math.radians(settings.noise.imu_sigma_deg)
    base = None if plain else tuple(_imu_channels(m0, 1, Ts, ("angle",), "imu0"))
    sets = [
        SensorSet(BASE, base),
        SensorSet("angle @ IMU rate", tuple(_imu_channels(m0, r, Ts, ("angle",), "imu0")), (BASE,)),
        SensorSet("angle + rate @ control rate", tuple(_imu_channels(m0, 1, Ts, ("angle", "rate"), "imu0")), (BASE,)),
        SensorSet(
            "angle + rate @ IMU rate",
            tuple(_imu_channels(m0, r, Ts, ("angle", "rate"), "imu0")),
            (BASE, "angle @ IMU rate"),
        ),
    ]
    if len(imus) > 1 or two_imus:
        m1 = imus[1] if len(imus) > 1 else m0
        ar = ("angle", "rate")
        both = _imu_channels(m0, r, Ts, ar, "imu0") + _imu_channels(m1, r, Ts, ar, "imu1")
        inner = (BASE, "angle @ IMU rate", "angle + rate @ IMU rate")
        sets.append(SensorSet("two IMUs angle + rate", tuple(both), inner))
    return tuple(sets)


def parse_set(spec: str, settings: Settings) -> SensorSet:
    """A set named by its channels, ``"imu0.angle,imu1.rate"``: each as configured (rate, σ, latency).

    Raises
    ------
    ConfigError
        A channel the config's ``[sensors]`` does not have, or an empty set.
    """
    known = {c.name: c for c in configured_set(settings).channels or ()}
    names = [p.strip() for p in spec.split(",") if p.strip()]
    if not names:
        raise ConfigError(f"--sensor-set {spec!r}: expected channel names such as imu0.angle,imu0.rate")
    for nm in names:
        if nm not in known:
            raise ConfigError(
                f"--sensor-set {spec!r}: {nm!r} is not a configured channel (the config has {', '.join(known)})"
            )
    if len(set(names)) != len(names):
        raise ConfigError(f"--sensor-set {spec!r}: a channel is named twice")
    return SensorSet(",".join(names), tuple(known[nm] for nm in names))


@dataclass(frozen=True, eq=False)
class SensorSetTable:
    """The causal limit of every (scenario, sensor set) at one chatter cap."""

    sets: tuple[SensorSet, ...]
    scenarios: tuple[str, ...]
    limits: dict[tuple[str, str], CausalLimit]
    """``(scenario, set name) -> CausalLimit``."""
    chatter_cap_Nm: float
    noise_margin: float
    n_taps: int
    n_fast: int


def sensor_set_limits(
    model: RollModel,
    settings: Settings,
    scenarios: Sequence[Scenario],
    sets: Sequence[SensorSet],
    chatter_cap_Nm: float,
    *,
    n_taps: int = 200,
    n_fast: int = DEFAULT_FAST_TAPS,
    noise_margin: float = DEFAULT_NOISE_MARGIN,
    progress: Callable[[CausalLimit], None] | None = None,
    base_results: Sequence[CausalLimit] = (),
) -> SensorSetTable:
    """The causal limit (:func:`cwstab.limit.causal_limit`) of each scenario through each sensor set.

    A set's search starts at the least settle of the sets it contains (:attr:`SensorSet.contains`; the result
    does not depend on it). ``progress`` is called with each result as it is found. ``base_results``: today's
    :func:`~cwstab.limit.causal_limit` of some scenarios with the same cap, taps and margin, reused for the set
    ``angle @ control rate`` when it is today's (not computed twice).
    """
    out: dict[tuple[str, str], CausalLimit] = {}
    reuse = {
        r.scenario: r
        for r in base_results
        if (r.chatter_cap_Nm, r.n_taps, r.noise_margin, r.channels) == (chatter_cap_Nm, n_taps, noise_margin, ())
    }
    for sc in scenarios:
        for s in sets:
            if s.name == BASE and s.channels is None and sc.name in reuse:
                out[(sc.name, s.name)] = reuse[sc.name]
                continue
            known = [out[(sc.name, c)].settling_time_s for c in s.contains if (sc.name, c) in out]
            res = causal_limit(
                model,
                settings,
                sc,
                chatter_cap_Nm,
                n_taps=n_taps,
                noise_margin=noise_margin,
                channels=s.channels,
                n_fast=n_fast,
                sensor_set=s.name,
                hint_s=min(known) if known else None,
            )
            out[(sc.name, s.name)] = res
            if progress is not None:
                progress(res)
    names = tuple(sc.name for sc in scenarios)
    return SensorSetTable(tuple(sets), names, out, chatter_cap_Nm, noise_margin, n_taps, n_fast)


def sensor_table_text(table: SensorSetTable) -> list[str]:
    """The table as markdown rows (scenarios × sets, least settle in s)."""
    names = [s.name for s in table.sets]
    lines = ["| scenario | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for sc in table.scenarios:
        cells = [settle_text(table.limits[(sc, n)].settling_time_s) for n in names]
        lines.append(f"| {sc} | " + " | ".join(cells) + " |")
    return lines


def sensor_markdown(table: SensorSetTable, settings: Settings, command: str) -> str:
    """The sensor-set section of ``limit.md``: the table, the channels of each set and the command."""
    Ts = settings.mpc.Ts
    lines = [
        "",
        "## The causal limit per sensor set",
        "",
        (
            "Least settling time (s) any linear time-invariant controller reaches through each sensor set, at the same "
            f"torque chatter cap of {table.chatter_cap_Nm:g} N·m (steady-state RMS from every channel's noise), band "
            f"less {table.noise_margin:g} × the tip noise RMS, {table.n_taps} taps per lifted FIR "
            f"on the control-rate angle, {table.n_fast} on every other lifted channel; a rate channel's DC gain is 0; "
            "docs/limit.md). The band's noise floor is the config's angle σ for every set."
        ),
        "",
        *sensor_table_text(table),
        "",
        *(f"- {s.name}: {s.describe(Ts)}" for s in table.sets),
        "",
        f"Reproduce: `{command}`",
    ]
    return "\n".join(lines) + "\n"
