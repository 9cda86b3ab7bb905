"""Test logs: :class:`RollLog` and :func:`load_log`, which validates everything it reads.

A log is a CSV file with a header row. The canonical columns (``../shared/DESIGN.md``) are

- ``time_s`` — sample time, s, strictly increasing and uniformly sampled;
- ``roll_rad`` or ``roll_deg`` — measured roll angle;
- ``motor_torque_Nm`` — commanded total motor torque, N·m;
- ``disturbance_torque_Nm`` — known applied torque (weights), N·m, optional;
- ``weight_lb`` / ``weight_kg`` — a wingtip weight, optional, converted to torque ``m·g·arm``;
- ``roll_rate_rad_s`` or ``roll_rate_deg_s`` — a gyro's measured roll rate, optional (its noise is identified);
- ``imuN_roll_rad`` / ``imuN_roll_deg`` and ``imuN_rate_rad_s`` / ``imuN_rate_deg_s`` (N = 0, 1) — the channels of
  the ``[sensors]`` IMUs (``cwstab simulate-log --config``), optional, read into :attr:`RollLog.sensors`;
  :func:`check_sensor_columns` requires the configured ones.

Other header names are mapped with ``columns={"roll": "IMU_roll", ...}`` (the CLI's
``--columns roll=IMU_roll,...``). Every problem raises :class:`cwstab.errors.LogError` with one
line naming the file, the column and the row (1-based data row; the file line is row + 1).
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cwstab.config.sensors import SensorSettings, channel_names
from cwstab.errors import LogError
from cwstab.fileio import sha256_file
from cwstab.units import G0, LB_KG
from cwstab.validate import FloatArray

CANONICAL = {
    "time": "time_s",
    "roll": "roll_rad",
    "roll_rad": "roll_rad",
    "roll_deg": "roll_deg",
    "motor": "motor_torque_Nm",
    "disturbance": "disturbance_torque_Nm",
    "weight_lb": "weight_lb",
    "weight_kg": "weight_kg",
    "rate": "roll_rate_rad_s",
    "rate_deg": "roll_rate_deg_s",
}
"""Keys accepted by the column mapping and the canonical column each one names."""

MIN_SAMPLES = 20
"""Fewest data rows a log may have."""


class LogWarning(UserWarning):
    """Something in a log was repaired (e.g. resampled); the message says what."""


@dataclass(frozen=True, eq=False)
class RollLog:
    """One validated, uniformly sampled test log (SI units inside).

    Attributes
    ----------
    path : str
        File the log was read from.
    t : (n,) array
        Sample times, s (uniform, starting where the file starts).
    theta : (n,) array
        Measured roll angle, rad.
    tau_m : (n,) array
        Commanded motor torque, N·m.
    tau_d : (n,) array
        Known disturbance torque (weights), N·m; zeros when the log has none.
    Ts : float
        Sample time, s.
    sha256 : str
        Hash of the file's bytes (empty for logs built in memory).
    notes : tuple of str
        What the loader repaired (resampling), for the user.
    """

    path: str
    t: FloatArray
    theta: FloatArray
    tau_m: FloatArray
    tau_d: FloatArray
    Ts: float
    sha256: str = ""
    notes: tuple[str, ...] = ()
    roll_column: str = ""
    """Header of the roll column in the file (for messages)."""
    roll_unit: str = "rad"
    """Unit the file states for the roll column: ``"rad"`` or ``"deg"`` (``theta`` is always rad)."""
    source: Mapping[str, object] = field(default_factory=dict)
    """What the import found, for ``[[source.logs]]`` of model.toml (flight logs: topics, armed spans, ...)."""
    armed: NDArray[np.bool_] | None = None
    """Per sample, whether the vehicle was armed (flight logs; ``None`` when unknown)."""
    rate: FloatArray | None = None
    """Measured roll rate (a gyro), rad/s, per sample; ``None`` when the log has no rate column."""
    sensors: Mapping[str, FloatArray] = field(default_factory=dict)
    """The IMU channels the log holds (``imu0.angle`` rad, ``imu0.rate`` rad/s, ``imu1...``), per sample."""

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Length of the log, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def name(self) -> str:
        """File name without directories."""
        return Path(self.path).name


SENSOR_COLUMNS = {"angle": ("roll_rad", "roll_deg"), "rate": ("rate_rad_s", "rate_deg_s")}
"""Column suffixes of an IMU channel (``imu0_roll_rad`` ...): the SI one first, then the degrees one."""


def sensor_columns(channel: str) -> tuple[str, str]:
    """The two accepted headers of channel ``imuN.kind`` (rad first, deg second)."""
    imu, kind = channel.split(".")
    rad, deg = SENSOR_COLUMNS[kind]
    return f"{imu}_{rad}", f"{imu}_{deg}"


def _sensor_arrays(path: Path, rows: list[list[str]], index: Mapping[str, int]) -> dict[str, FloatArray]:
    """Every ``imuN_*`` channel in the header, in SI units."""
    out: dict[str, FloatArray] = {}
    for i in range(2):
        for kind in SENSOR_COLUMNS:
            rad, deg = sensor_columns(f"imu{i}.{kind}")
            if rad in index:
                out[f"imu{i}.{kind}"] = _column(path, rows, index[rad], rad)
            elif deg in index:
                out[f"imu{i}.{kind}"] = np.deg2rad(_column(path, rows, index[deg], deg))
    return out


def check_sensor_columns(log: RollLog, sensors: SensorSettings) -> None:
    """Require every channel ``sensors`` configures in ``log`` (a one-line :class:`LogError` naming the column).

    The default (no ``[sensors]``) needs only the roll column. ``imu0.angle`` is also satisfied by the roll
    column and ``imu0.rate`` by ``roll_rate_*``; two IMUs need both IMUs' columns.
    """
    if sensors.is_default:
        return
    have = set(log.sensors) | {"imu0.angle"} | ({"imu0.rate"} if log.rate is not None else set())
    if len(sensors.imu) == 2 and not any(c.startswith("imu1.") for c in log.sensors):
        raise LogError(
            f"{log.path}: [sensors] declares two IMUs but the log has columns of one only "
            f"(expected {' and '.join(sensor_columns(c)[0] for c in channel_names(sensors) if c.startswith('imu1.'))})"
        )
    for c in channel_names(sensors):
        if c not in have:
            rad, deg = sensor_columns(c)
            raise LogError(f"{log.path}: no column {rad!r} or {deg!r} for the configured channel {c} ([sensors])")


def parse_columns(spec: str | None) -> dict[str, str]:
    """Parse ``"roll=IMU_roll,motor=cmd"`` into ``{"roll": "IMU_roll", "motor": "cmd"}``.

    Keys are those of :data:`CANONICAL`; a key ``roll_deg`` says the mapped column is in degrees.
    """
    out: dict[str, str] = {}
    if not spec:
        return out
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        key, sep, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not value:
            raise LogError(f"--columns: expected KEY=COLUMN pairs separated by commas, got {part!r}")
        if key not in CANONICAL:
            raise LogError(f"--columns: unknown key {key!r} (expected one of {', '.join(sorted(CANONICAL))})")
        out[key] = value
    return out


def _header_names(columns: Mapping[str, str] | None) -> dict[str, str]:
    """Canonical column -> header name in the file."""
    names = {c: c for c in set(CANONICAL.values())}
    for key, header in (columns or {}).items():
        if key not in CANONICAL:
            raise LogError(f"columns: unknown key {key!r} (expected one of {', '.join(sorted(CANONICAL))})")
        canon = CANONICAL[key]
        names[canon] = header
        if canon in ("roll_rad", "roll_deg"):  # a mapped roll column replaces both defaults
            names["roll_deg" if canon == "roll_rad" else "roll_rad"] = ""
        if canon in ("roll_rate_rad_s", "roll_rate_deg_s"):
            names["roll_rate_deg_s" if canon == "roll_rate_rad_s" else "roll_rate_rad_s"] = ""
    return names


def _column(path: Path, rows: list[list[str]], idx: int, header: str) -> FloatArray:
    """Convert one column to floats, naming the first bad row."""
    cells = [r[idx] for r in rows]
    try:
        arr = np.array(cells, dtype=float)
    except ValueError:
        for i, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                shown = cell if cell.strip() else "an empty cell"
                raise LogError(
                    f"{path}: column {header!r}, row {i + 1} (line {i + 2}): {shown!r} is not a number"
                ) from None
        raise  # pragma: no cover - np.array and float() agree
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise LogError(f"{path}: column {header!r}, row {i + 1} (line {i + 2}): {cells[i]!r} is not finite")
    return arr


def _read_table(path: Path) -> tuple[list[str], list[list[str]]]:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogError(f"{path}: cannot read log ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not a UTF-8 text file (byte {exc.start})") from None
    if not text.strip():
        raise LogError(f"{path}: empty file (expected a header row and data rows)")
    try:
        table = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    except csv.Error as exc:
        raise LogError(f"{path}: not a valid CSV file ({exc})") from None
    if not table:
        raise LogError(f"{path}: no header row (the file holds only separators; expected a CSV header and data rows)")
    header = [h.strip() for h in table[0]]
    rows = table[1:]
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise LogError(f"{path}: row {i + 1} (line {i + 2}) has {len(r)} fields, the header has {len(header)}")
    return header, rows


def load_log(
    path: Path | str,
    columns: Mapping[str, str] | None = None,
    *,
    arm_m: float = 5.5,
    resample: bool = False,
    rel_tol: float = 0.05,
    max_gap: float = 1.5,
    min_samples: int = MIN_SAMPLES,
) -> RollLog:
    """Read and validate one test log.

    Parameters
    ----------
    path : path-like
        CSV file.
    columns : mapping, optional
        Column mapping ``key -> header`` with keys from :data:`CANONICAL`.
    arm_m : float
        Moment arm of weights in ``weight_lb`` / ``weight_kg`` columns, m (the wing's d/2).
    resample : bool
        Resample irregular timestamps onto a uniform grid (linear interpolation, with a
        :class:`LogWarning`) instead of rejecting them. Gaps are never interpolated.
    rel_tol : float
        Largest accepted deviation of a time step from the median step, as a fraction of it.
    max_gap : float
        A step longer than ``max_gap`` median steps is a gap (always an error).
    min_samples : int
        Fewest data rows accepted.

    Returns
    -------
    RollLog
        Uniformly sampled log in SI units.

    Raises
    ------
    LogError
        On anything unreadable or inconsistent, naming file, column and row.
    """
    path = Path(path)
    header, rows = _read_table(path)
    if not rows:
        raise LogError(f"{path}: header only, no data rows")
    names = _header_names(columns)
    index = {h: i for i, h in enumerate(header)}
    if len(index) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise LogError(f"{path}: column {dup!r} appears twice in the header")
    found = ", ".join(header)

    def optional(canon: str) -> FloatArray | None:
        h = names[canon]
        return _column(path, rows, index[h], h) if h and h in index else None

    def required(canon: str) -> FloatArray:
        v = optional(canon)
        if v is None:
            raise LogError(f"{path}: no column {names[canon]!r} (found: {found})")
        return v

    t = required("time_s")
    roll_rad = optional("roll_rad")
    roll_deg = optional("roll_deg")
    if roll_rad is not None:
        theta, roll_col, roll_unit = roll_rad, names["roll_rad"], "rad"
    elif roll_deg is not None:
        theta, roll_col, roll_unit = np.deg2rad(roll_deg), names["roll_deg"], "deg"
    else:
        wanted = " or ".join(repr(names[c]) for c in ("roll_rad", "roll_deg") if names[c])
        raise LogError(f"{path}: no roll column {wanted} (found: {found})")
    tau_m = required("motor_torque_Nm")
    tau_d = np.zeros_like(t)
    dist = optional("disturbance_torque_Nm")
    if dist is not None:
        tau_d = tau_d + dist
    for canon, kg_per_unit in (("weight_lb", LB_KG), ("weight_kg", 1.0)):
        w = optional(canon)
        if w is not None:
            tau_d = tau_d + w * kg_per_unit * G0 * arm_m
    rate = optional("roll_rate_rad_s")
    rate_deg = optional("roll_rate_deg_s")
    if rate is None and rate_deg is not None:
        rate = np.deg2rad(rate_deg)
    sensors = _sensor_arrays(path, rows, index)
    if t.size < min_samples:
        raise LogError(f"{path}: too short, {t.size} data rows (expected at least {min_samples})")

    tname = names["time_s"]
    dt = np.diff(t)
    nonpos = np.flatnonzero(dt <= 0.0)
    if nonpos.size:
        i = int(nonpos[0]) + 1
        what = "duplicate timestamp" if dt[i - 1] == 0.0 else "time goes backwards"
        raise LogError(
            f"{path}: column {tname!r}, row {i + 1} (line {i + 2}): {what} "
            f"({t[i]:.9g} s after {t[i - 1]:.9g} s; expected strictly increasing)"
        )
    Ts = float(np.median(dt))
    gaps = np.flatnonzero(dt > max_gap * Ts)
    if gaps.size:
        i = int(gaps[0]) + 1
        raise LogError(
            f"{path}: column {tname!r}, row {i + 1} (line {i + 2}): gap of {dt[i - 1]:.6g} s in the "
            f"sampling (the median step is {Ts:.6g} s)"
        )
    notes: tuple[str, ...] = ()
    irregular = np.flatnonzero(np.abs(dt - Ts) > rel_tol * Ts)
    if irregular.size:
        i = int(irregular[0]) + 1
        if not resample:
            raise LogError(
                f"{path}: column {tname!r}, row {i + 1} (line {i + 2}): irregular sampling, step "
                f"{dt[i - 1]:.6g} s vs median {Ts:.6g} s (tolerance {100 * rel_tol:g} %; use --resample)"
            )
        n = math.floor((t[-1] - t[0]) / Ts + 1e-9) + 1
        grid = t[0] + Ts * np.arange(n)
        theta, tau_m, tau_d = (np.interp(grid, t, v) for v in (theta, tau_m, tau_d))
        rate = None if rate is None else np.interp(grid, t, rate)
        sensors = {c: np.interp(grid, t, v) for c, v in sensors.items()}
        note = (
            f"{path}: resampled {irregular.size} irregular steps onto a uniform {Ts:.6g} s grid (first at row {i + 1})"
        )
        warnings.warn(note, LogWarning, stacklevel=2)
        notes = (note,)
        t = grid
    else:
        # jitter within tolerance: the samples are taken as uniform at the mean step
        Ts = float((t[-1] - t[0]) / (t.size - 1))
    return RollLog(
        path=str(path),
        t=t,
        theta=theta,
        tau_m=tau_m,
        tau_d=tau_d,
        Ts=Ts,
        sha256=sha256_file(path),
        notes=notes,
        roll_column=roll_col,
        roll_unit=roll_unit,
        rate=rate,
        sensors=sensors,
    )


def crop_log(log: RollLog, t_from: float | None, t_to: float | None, *, min_samples: int = MIN_SAMPLES) -> RollLog:
    """The part of ``log`` between ``t_from`` and ``t_to`` (s from the log's first sample; ``--from/--to``).

    Time restarts at 0 at the first kept sample. Raises :class:`LogError` (one line naming the file) when the
    span is empty, reversed, starts past the log's end, or keeps fewer than ``min_samples`` rows.
    """
    if t_from is None and t_to is None:
        return log
    dur = log.duration
    lo = 0.0 if t_from is None else t_from
    hi = dur if t_to is None else t_to
    if math.isfinite(lo) and lo >= dur:
        raise LogError(f"{log.path}: --from {lo:g} s: past the end of the log ({dur:.6g} s long)")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0.0 or hi <= lo:
        raise LogError(
            f"{log.path}: --from {lo:g} s --to {hi:g} s: expected 0 <= --from < --to (s from the log's start)"
        )
    rel = log.t - log.t[0]
    keep = (rel >= lo - 1e-9 * log.Ts) & (rel <= hi + 1e-9 * log.Ts)
    n = int(keep.sum())
    if n < min_samples:
        raise LogError(
            f"{log.path}: --from {lo:g} s --to {hi:g} s keeps {n} rows (expected at least {min_samples}); "
            "widen the span"
        )
    t = log.t[keep]
    note = f"{log.path}: cropped to {lo:g}–{min(hi, dur):.6g} s of {dur:.6g} s ({n} of {log.n} samples, --from/--to)"
    return RollLog(
        path=log.path,
        t=t - t[0],
        theta=log.theta[keep],
        tau_m=log.tau_m[keep],
        tau_d=log.tau_d[keep],
        Ts=log.Ts,
        sha256=log.sha256,
        notes=(*log.notes, note),
        roll_column=log.roll_column,
        roll_unit=log.roll_unit,
        source={**log.source, "span_s": [lo, min(hi, dur)]},
        armed=None if log.armed is None else log.armed[keep],
        rate=None if log.rate is None else log.rate[keep],
        sensors={c: v[keep] for c, v in log.sensors.items()},
    )
