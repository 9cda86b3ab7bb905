"""From a sweep's raw columns to its table (one row per sample × scenario × controller) and its summary.

Each row carries the sampled parameters, the seeds, every metric of ``metrics.csv`` (plus the sensor gate's
counters and the RMS torque), the linear loop's spectral radius and ``unstable``, and ``rerun_toml``: a
TOML file that is at once a ``cwstab compare`` config and a ``--plant-model`` file for that one run::

    cwstab compare [--model DESIGN_MODEL] --config rerun.toml --plant-model rerun.toml \\
        --scenario SCENARIO --controller CONTROLLER

(its first comment line is that command). The summary has one row per scenario × controller: p50, p95, p99
and max of the settling time, peak, IAE and RMS torque; the mean and p95 saturated fraction; the fractions
unstable and not settled with their Wilson 95 % intervals.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pandas as pd

from cwstab.artifacts.sweep import SUMMARY_COLUMNS
from cwstab.config import Settings
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import plant_tables
from cwstab.simulate.scenarios import BUILTIN_TABLES, IMU_FAULT_TABLES
from cwstab.simulate.turbulence import DEFAULT_TURBULENCE
from cwstab.sweep.ensemble import MOTOR_PARAMS
from cwstab.sweep.run import OUT_METRICS, SweepRun, wilson


def toml_value(v: Any) -> str:
    """One TOML value (floats round-trip)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return "nan" if math.isnan(f) else repr(f)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):  # a scenario's [sensor] faults: an inline table (of inline tables)
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} to TOML")  # pragma: no cover


def _table(name: str, values: dict[str, Any]) -> str:
    if name == "sensors":  # the IMUs are an array of tables, [[sensors.imu]]
        imus = values.get("imu", [])
        return "\n".join(
            "\n".join(["[[sensors.imu]]", *(f"{k} = {toml_value(v)}" for k, v in m.items())]) + "\n" for m in imus
        )
    return "\n".join([f"[{name}]", *(f"{k} = {toml_value(v)}" for k, v in values.items())]) + "\n"


def base_tables(settings: Settings) -> dict[str, dict[str, Any]]:
    """The settings sections that differ from the defaults (what a rerun config must state)."""
    default = Settings().to_dict()
    mine = settings.to_dict()
    out: dict[str, dict[str, Any]] = {}
    for sec, vals in mine.items():
        if sec in ("scenarios", "sweep") or not isinstance(vals, dict):
            continue
        diff = {k: v for k, v in vals.items() if default.get(sec, {}).get(k) != v}  # [sensors]: absent by default
        if diff:
            out[sec] = diff
    return out


def scenario_table(settings: Settings, name: str, model: RollModel | None = None) -> dict[str, Any]:
    """The description table of scenario ``name`` (config, the sweep's turbulence default, built-in, or the
    τmax-relative set of ``model``: cwstab.simulate.plant_scenarios)."""
    if name in settings.scenarios:
        return dict(settings.scenarios[name])
    if name == "turbulence":
        return dict(DEFAULT_TURBULENCE)
    if name in BUILTIN_TABLES:
        return dict(BUILTIN_TABLES[name])
    if name in IMU_FAULT_TABLES:
        return dict(IMU_FAULT_TABLES[name])
    return dict(plant_tables(model or RollModel.nominal(), settings.wing.tau_max_Nm)[name])


def rerun_toml(
    run: SweepRun, i: int, scenario: str, controller: str, base: dict[str, dict[str, Any]], model_arg: str
) -> str:
    """The rerun file of sample ``i`` on ``scenario`` × ``controller`` (see the module docstring)."""
    ens = run.spec.ensemble
    st = run.spec.settings
    tables = {k: dict(v) for k, v in base.items()}
    tables.setdefault("noise", {})["seed"] = int(ens.noise_seed[i])
    tables["noise"]["imu_sigma_deg"] = st.noise.imu_sigma_deg
    tables.setdefault("mpc", {})["qp_backend"] = "daqp"
    if run.spec.plant == "motors":
        m = ens.motors(st.motors, i)
        tables["motors"] = {k: getattr(m, k) for k in MOTOR_PARAMS}
        tables.setdefault("sim", {})["plant"] = "motors"
    sc = scenario_table(st, scenario, run.spec.model)
    if sc.get("kind") == "turbulence":
        sc["seed"] = int(ens.turb_seed[i])
    cmd = (
        f"cwstab compare{model_arg} --config rerun.toml --plant-model rerun.toml "
        f"--scenario {scenario} --controller {controller}"
    )
    head = f"# {cmd}\n# sweep sample {i}\n"
    plant = {"J": float(ens.J[i]), "K": float(ens.K[i]), "B": float(ens.B[i]), "Td": float(ens.Td[i])}
    body = [_table("model", plant)]
    body += [_table(k, v) for k, v in tables.items()]
    if scenario in st.scenarios or scenario not in BUILTIN_TABLES or sc.get("kind") == "turbulence":
        body.append(_table(f"scenarios.{scenario}", sc))
    return head + "\n".join(body)


def sweep_frame(run: SweepRun, model_arg: str = "") -> pd.DataFrame:
    """One row per sample × scenario × controller (plan order), with parameters, seeds, metrics, rerun file."""
    c = run.columns
    ens = run.spec.ensemble
    idx = c["sample"].astype(np.int64)
    df = pd.DataFrame(
        {
            "sample": idx,
            "scenario": c["scenario"].astype(str),
            "controller": c["controller"].astype(str),
            "J": ens.J[idx],
            "K": ens.K[idx],
            "B": ens.B[idx],
            "Td": ens.Td[idx],
            "noise_seed": ens.noise_seed[idx],
            "turb_seed": ens.turb_seed[idx],
            "imu_sigma_deg": np.full(idx.size, run.spec.settings.noise.imu_sigma_deg),
        }
    )
    if run.spec.plant == "motors":
        for j, k in enumerate(MOTOR_PARAMS):
            df[f"motors_{k}"] = run.spec.settings.motors.__getattribute__(k) * ens.motor_factor[idx, j]
    for k in OUT_METRICS:
        df[k] = c[k]
    for k in ("qp_fallbacks", "rejected_samples", "sensor_failures"):
        df[k] = df[k].astype(np.int64)
    df["radius"] = c["radius"]
    df["unstable"] = c["unstable"].astype(bool)
    base = base_tables(run.spec.settings)
    df["rerun_toml"] = [
        rerun_toml(run, int(i), s, ctl, base, model_arg)
        for i, s, ctl in zip(idx.tolist(), df["scenario"].tolist(), df["controller"].tolist(), strict=True)
    ]
    return df


def _q(x: np.ndarray, q: float) -> float:
    """Quantile without interpolation (``inf`` = did not settle stays ``inf``); NaN when empty."""
    x = x[~np.isnan(x)]
    return float(np.quantile(x, q, method="inverted_cdf")) if x.size else math.nan


def summary_frame(df: pd.DataFrame) -> pd.DataFrame:
    """``summary.csv`` (see the module docstring), in the sweep's scenario and controller order."""
    rows = []
    for (sc, ctl), g in df.groupby(["scenario", "controller"], sort=False):
        n = len(g)
        row: dict[str, Any] = {"scenario": sc, "controller": ctl, "runs": n}
        for key, col, unit in (
            ("settle", "settling_time_s", "s"),
            ("peak", "peak_tip_m", "m"),
            ("iae", "iae_m_s", "m_s"),
            ("torque_rms", "torque_rms_Nm", "Nm"),
        ):
            x = g[col].to_numpy(dtype=float)
            for q, lab in ((0.5, "p50"), (0.95, "p95"), (0.99, "p99"), (1.0, "max")):
                row[f"{key}_{lab}_{unit}"] = _q(x, q)
        sat = g["saturated_frac"].to_numpy(dtype=float)
        row["saturated_mean"] = float(sat.mean())
        row["saturated_p95"] = _q(sat, 0.95)
        k_u = int(g["unstable"].sum())
        k_n = int(np.isinf(g["settling_time_s"].to_numpy(dtype=float)).sum())
        if np.isnan(g["radius"].to_numpy(dtype=float)).all():  # not evaluated (motors plant)
            row["unstable_frac"] = row["unstable_lo95"] = row["unstable_hi95"] = math.nan
        else:
            row["unstable_frac"] = k_u / n
            row["unstable_lo95"], row["unstable_hi95"] = wilson(k_u, n)
        row["not_settled_frac"] = k_n / n
        row["not_settled_lo95"], row["not_settled_hi95"] = wilson(k_n, n)
        rows.append(row)
    return pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))


def worst_rows(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario × controller the worst row: the longest settling time (inf first), then the largest peak."""
    out = []
    for _, g in df.groupby(["scenario", "controller"], sort=False):
        s = g["settling_time_s"].to_numpy(dtype=float)
        s = np.where(np.isnan(s), -1.0, s)
        order = np.lexsort((-g["peak_tip_m"].to_numpy(dtype=float), -s))
        out.append(g.iloc[int(order[0])])
    return pd.DataFrame(out)


def replace_noise(settings: Settings, sigma_deg: float | None) -> Settings:
    """``settings`` with the IMU σ replaced (``None`` keeps it)."""
    if sigma_deg is None:
        return settings
    return dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=sigma_deg))
