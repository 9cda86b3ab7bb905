"""``trajectories.csv``: every sample of every run of a comparison (long format), writer and reader."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cwstab.errors import ReportError
from cwstab.fileio import atomic_write_text
from cwstab.simulate.closed_loop import SimResult
from cwstab.validate import FloatArray

FILE_NAME = "trajectories.csv"
HEADER = (
    "time_s",
    "scenario",
    "controller",
    "theta_rad",
    "tip_m",
    "tau_applied_Nm",
    "tau_w_true_Nm",
    "tau_w_est_Nm",
)
"""Columns of ``trajectories.csv``, exactly (an empty ``tau_w_est_Nm``: the controller has no estimate)."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One run of ``trajectories.csv`` (arrays of equal length)."""

    scenario: str
    controller: str
    t: FloatArray
    """Time, s."""
    tip: FloatArray
    """True wingtip displacement, m."""
    tau_applied: FloatArray
    """Torque acting on the wing, N·m."""
    tau_w: FloatArray
    """True wind torque, N·m."""
    tau_w_hat: FloatArray
    """Controller's wind-torque estimate, N·m (NaN without an estimator)."""


def trajectories_text(runs: Mapping[tuple[str, str], SimResult]) -> str:
    """``trajectories.csv`` text, one row per sample per run, runs in the mapping's order."""
    buf = io.StringIO()
    buf.write(",".join(HEADER) + "\n")
    for (sc, c), r in runs.items():
        cols = np.column_stack([r.t, r.theta, r.tip, r.tau_applied, r.tau_w, r.tau_w_hat])
        for row in cols:
            t, th, tip, ta, tw, twh = (float(x) for x in row)
            est = "" if math.isnan(twh) else f"{twh:.9g}"
            buf.write(f"{t:.3f},{sc},{c},{th:.9g},{tip:.9g},{ta:.9g},{tw:.9g},{est}\n")
    return buf.getvalue()


def write_trajectories(path: Path, runs: Mapping[tuple[str, str], SimResult]) -> Path:
    """Write ``trajectories.csv`` atomically; returns the path."""
    atomic_write_text(Path(path), trajectories_text(runs))
    return Path(path)


def read_trajectories(path: Path) -> dict[tuple[str, str], Trajectory]:
    """Read ``trajectories.csv`` into one :class:`Trajectory` per (scenario, controller)."""
    import pandas as pd  # here, not at module level: `cwstab compare` writes this file without pandas (≈ 0.5 s of CPU)

    try:
        df = pd.read_csv(path, dtype={"scenario": str, "controller": str}, keep_default_na=False)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: cannot read trajectories ({exc})") from None
    missing = [c for c in HEADER if c not in df.columns]
    if missing:
        raise ReportError(f"{path}: missing column(s) {', '.join(missing)} (expected {', '.join(HEADER)})")
    num = {}
    for c in ("time_s", "tip_m", "tau_applied_Nm", "tau_w_true_Nm", "tau_w_est_Nm"):
        raw = df[c].astype(str).str.strip()
        vals = pd.to_numeric(raw.replace("", "nan"), errors="coerce")
        bad = vals.isna() & ~raw.str.lower().isin(["", "nan"])
        if c != "tau_w_est_Nm":
            bad |= vals.isna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise ReportError(f"{path}: row {i + 2}: column {c}: expected a number, got {df[c].iloc[i]!r}")
        num[c] = vals.to_numpy(dtype=float)
    out: dict[tuple[str, str], Trajectory] = {}
    groups = df.groupby(["scenario", "controller"], sort=False).indices
    for (sc, ctrl), idx in groups.items():
        t = num["time_s"][idx]
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise ReportError(f"{path}: run {sc}/{ctrl}: time_s not strictly increasing")
        cols = (num[c][idx] for c in ("tip_m", "tau_applied_Nm", "tau_w_true_Nm", "tau_w_est_Nm"))
        out[(str(sc), str(ctrl))] = Trajectory(str(sc), str(ctrl), t, *cols)
    if not out:
        raise ReportError(f"{path}: no trajectory rows")
    return out
