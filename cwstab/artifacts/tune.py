"""What ``cwstab tune`` writes and ``cwstab report`` reads: pareto.csv, trials.csv and chosen.toml.

``pareto.csv`` / ``trials.csv`` have the columns :data:`PARETO_COLUMNS` (one row per non-dominated
feasible design / per finished trial): trial number, whether it is the base design, the objectives, the
constraint measurements, the ratios to the limit and every searched parameter (empty when a trial did
not use it), then the parameters of another wind-torque structure the trials searched (``gust_tau_s``,
``kalman_q_gust``: :func:`cwstab.tune.space.search_space` asks the structures), only when a row has one.
``chosen.toml`` is a config file with the chosen design's ``[observer]`` and ``[mpc]`` (and
the ``[wing]`` and ``[noise]`` it was tuned for), accepted as it is by ``cwstab design --config``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cwstab.artifacts.csvio import csv_records
from cwstab.config import Settings
from cwstab.errors import ReportError

PARAM_COLUMNS = (
    "observer",
    "disturbance",
    "Np",
    "q_theta",
    "r_torque",
    "terminal_weight",
    "wind_filter_tau_s",
    "pole_1",
    "pole_2",
    "pole_3",
    "kalman_q_tau",
    "kalman_r",
    "pole_4",
    "rate_tau_s",
    "kalman_q_rate",
)
"""The searched parameters, in column order."""
PARETO_COLUMNS = (
    "trial",
    "is_default",
    "worst_settle_s",
    "chatter_Nm",
    "grid_worst_radius",
    "grid_unstable",
    "not_settled_frac",
    "settle_ratio",
    "peak_ratio",
    *PARAM_COLUMNS,
)
"""Columns of ``pareto.csv`` and ``trials.csv``, exactly."""
PARETO_FILE = "pareto.csv"
TRIALS_FILE = "trials.csv"
CHOSEN_FILE = "chosen.toml"


def _cell(v: Any) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else f"{v:.6g}"
    return str(v)


def rows_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """``pareto.csv`` / ``trials.csv`` text from rows keyed by :data:`PARETO_COLUMNS` (and any other searched
    parameter a row has, as a column after them, in order of appearance)."""
    extra = list(dict.fromkeys(c for r in rows for c in r if c not in PARETO_COLUMNS))
    columns = (*PARETO_COLUMNS, *extra)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def read_pareto_csv(path: Path | str) -> list[dict[str, str | float]]:
    """Rows of a ``pareto.csv`` (numbers as floats, ``observer``/``disturbance`` as text).

    Raises ReportError naming the file and row.
    """
    path = Path(path)
    out: list[dict[str, str | float]] = []
    for i, raw in csv_records(path, PARETO_COLUMNS, "the Pareto table"):
        row: dict[str, str | float] = {}
        for c in (*PARETO_COLUMNS, *(k for k in raw if k not in PARETO_COLUMNS and k is not None)):
            v = raw[c]
            if c in ("observer", "disturbance"):
                row[c] = v
                continue
            try:
                row[c] = float(v) if v != "" else math.nan
            except (TypeError, ValueError):
                raise ReportError(f"{path}: row {i}: {c}: expected a number, got {v!r}") from None
        out.append(row)
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, complex):
        return _toml_value(v.real) if v.imag == 0 else f"[{v.real!r}, {v.imag!r}]"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ReportError(f"chosen.toml: cannot write a value of type {type(v).__name__}")  # pragma: no cover


def chosen_toml(settings: Settings, header: Sequence[str] = ()) -> str:
    """A config TOML holding ``[wing]``, ``[noise]``, ``[observer]`` and ``[mpc]`` of ``settings``."""
    import dataclasses

    lines = [f"# {h}" for h in header]
    for section in ("wing", "noise", "observer", "mpc"):
        obj = getattr(settings, section)
        lines += ["", f"[{section}]"]
        for f in dataclasses.fields(obj):
            if f.name == "params":  # the wind-torque structures' own settings, as keys of [observer]
                lines += [f"{k} = {_toml_value(v)}" for k, v in obj.params]
                continue
            lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
    return "\n".join(lines).lstrip("\n") + "\n"
