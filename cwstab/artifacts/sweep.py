"""The output set of ``cwstab sweep`` (written as a set: staged, then moved in) and its reader.

Files in the sweep directory:

``sweep.parquet``
    One row per sample × scenario × controller (:func:`cwstab.sweep.results.sweep_frame`; pyarrow).
``summary.csv``
    Per scenario × controller, columns :data:`cwstab.sweep.results.SUMMARY_COLUMNS`.
``sweep.json``
    How the sweep ran: samples, seed, plant source, scenarios, controllers, chunks, workers, where, wall time,
    closed-loop steps, BLAS threads seen in the workers, the model file.
``cdf_settle_<scenario>.png``, ``settle_vs_params_<scenario>.png``, ``worst_<scenario>.png``
    Settling-time CDF per controller; settling time against each sampled parameter; the worst run of each
    controller, re-simulated by the single-run simulator from its rerun file.
``worst/<scenario>__<controller>.toml``
    The worst rows' rerun files (``cwstab compare --config F --plant-model F ...``, first line of each).
``sweep.md``
    The summary table, the figures, the worst cases and how to rerun them.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from cwstab.errors import ReportError

SUMMARY_COLUMNS = (
    "scenario",
    "controller",
    "runs",
    "settle_p50_s",
    "settle_p95_s",
    "settle_p99_s",
    "settle_max_s",
    "peak_p50_m",
    "peak_p95_m",
    "peak_p99_m",
    "peak_max_m",
    "iae_p50_m_s",
    "iae_p95_m_s",
    "iae_p99_m_s",
    "iae_max_m_s",
    "torque_rms_p50_Nm",
    "torque_rms_p95_Nm",
    "torque_rms_p99_Nm",
    "torque_rms_max_Nm",
    "saturated_mean",
    "saturated_p95",
    "unstable_frac",
    "unstable_lo95",
    "unstable_hi95",
    "not_settled_frac",
    "not_settled_lo95",
    "not_settled_hi95",
)
"""Columns of ``summary.csv``, exactly."""
PARQUET = "sweep.parquet"
SUMMARY = "summary.csv"
META = "sweep.json"
MARKDOWN = "sweep.md"


@dataclass(frozen=True, eq=False)
class SweepData:
    """A sweep directory read back."""

    path: Path
    table: pd.DataFrame
    summary: pd.DataFrame
    meta: dict[str, Any]


def write_sweep_files(
    stage: Path, table: pd.DataFrame, summary: pd.DataFrame, meta: dict[str, Any], worst: pd.DataFrame
) -> None:
    """Write sweep.parquet, summary.csv, sweep.json and worst/*.toml into ``stage`` (a staged directory)."""
    if tuple(summary.columns) != SUMMARY_COLUMNS:
        raise ReportError(f"summary: expected columns {', '.join(SUMMARY_COLUMNS)}")  # pragma: no cover
    table.to_parquet(stage / PARQUET, engine="pyarrow", index=False, compression="zstd")
    summary.to_csv(stage / SUMMARY, index=False, float_format="%.6g")
    (stage / META).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    (stage / "worst").mkdir()
    for r in worst.itertuples(index=False):
        (stage / "worst" / f"{r.scenario}__{r.controller}.toml").write_text(str(r.rerun_toml), encoding="utf-8")


def read_sweep(path: Path | str) -> SweepData:
    """Read a sweep directory back (ReportError naming the file when something is missing or malformed)."""
    d = Path(path)
    for f in (PARQUET, SUMMARY, META):
        if not (d / f).is_file():
            raise ReportError(f"{d / f}: sweep output not found (run cwstab sweep --out {d})")
    try:
        table = pd.read_parquet(d / PARQUET, engine="pyarrow")
        summary = pd.read_csv(d / SUMMARY)
        meta = json.loads((d / META).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ReportError(f"{d}: cannot read the sweep outputs ({exc})") from None
    if tuple(summary.columns) != SUMMARY_COLUMNS:
        raise ReportError(f"{d / SUMMARY}: expected columns {', '.join(SUMMARY_COLUMNS)}")
    return SweepData(d, table, summary, meta)


def rerun_doc(text: str) -> dict[str, Any]:
    """A rerun file parsed (its [model] is the plant; the rest is a config)."""
    doc: dict[str, Any] = tomllib.loads(text)
    return doc


__all__ = ["SUMMARY_COLUMNS", "SweepData", "read_sweep", "rerun_doc", "write_sweep_files"]
