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
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from cwstab.errors import ReportError
from cwstab.fileio import staged_dir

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


def _meta(result: Any) -> dict[str, Any]:
    run = result.run
    spec = run.spec
    sw = spec.settings.sweep
    cov = result.covariance
    return {
        "samples": spec.ensemble.n,
        "seed": sw.seed,
        "source": spec.ensemble.source,
        "covariance_origin": cov.origin if cov is not None else None,
        "spread": list(spec.ensemble.spread),
        "plant": spec.plant,
        "scenarios": [s.name for s in spec.scenarios],
        "controllers": list(spec.controllers),
        "imu_sigma_deg": spec.settings.noise.imu_sigma_deg,
        "chunks": run.chunks,
        "chunk_size": sw.chunk_size,
        "workers": run.workers,
        "where": run.where,
        "seconds": run.seconds,
        "steps": run.steps,
        "steps_per_s": run.steps / run.seconds if run.seconds > 0 else None,
        "blas_threads": run.blas_threads,
        "model": str(result.model_path) if result.model_path is not None else None,
        "design_model": {"J": spec.model.J, "K": spec.model.K, "B": spec.model.B, "Td": spec.model.Td},
    }


def _fmt(v: float, digits: int = 3) -> str:
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "not settled"
    return f"{v:.{digits}g}"


def summary_markdown(summary: pd.DataFrame) -> list[str]:
    """The summary as a Markdown table (settling, peak, torque, saturation, instability, not settled)."""
    head = (
        "| scenario | controller | runs | settle p50 / p95 / p99 / max (s) | peak p95 (m) | IAE p95 (m·s) "
        "| torque RMS p95 (N·m) | saturated (mean) | unstable [95 % CI] | not settled [95 % CI] |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in summary.itertuples(index=False):
        settle = " / ".join(_fmt(float(getattr(r, f"settle_{q}_s"))) for q in ("p50", "p95", "p99", "max"))
        uns = f"{100 * r.unstable_frac:.2f} % [{100 * r.unstable_lo95:.2f}, {100 * r.unstable_hi95:.2f}]"
        ns = f"{100 * r.not_settled_frac:.1f} % [{100 * r.not_settled_lo95:.1f}, {100 * r.not_settled_hi95:.1f}]"
        lines.append(
            f"| {r.scenario} | `{r.controller}` | {r.runs} | {settle} | {_fmt(float(r.peak_p95_m))} "
            f"| {_fmt(float(r.iae_p95_m_s))} | {_fmt(float(r.torque_rms_p95_Nm))} "
            f"| {100 * r.saturated_mean:.2f} % | {uns} | {ns} |"
        )
    return lines


def sweep_markdown(meta: dict[str, Any], summary: pd.DataFrame, worst: pd.DataFrame, figures: list[str]) -> str:
    """``sweep.md``."""
    lines = [
        "# Monte Carlo sweep",
        "",
        f"{meta['samples']} samples (seed {meta['seed']}), plant `{meta['plant']}` from: {meta['source']}"
        + (f" (model.toml {meta['covariance_origin']})" if meta.get("covariance_origin") else "")
        + f"; IMU noise σ = {meta['imu_sigma_deg']:g}° with its own seed per sample; scenarios "
        + ", ".join(f"`{s}`" for s in meta["scenarios"])
        + ". Controllers designed once on the design model "
        + ", ".join(f"{k} = {v:g}" for k, v in meta["design_model"].items() if v is not None)
        + ".",
        "",
        (
            f"Ran {meta['steps']:,} closed-loop steps in {meta['seconds']:.1f} s on {meta['where']} "
            f"({meta['chunks']} chunks of ≤ {meta['chunk_size']} samples, BLAS threads per worker: "
            f"{meta['blas_threads']})."
        ),
        "",
        (
            "*Unstable*: the linear closed loop of the controller's law on that plant has a pole on or outside the "
            "unit circle. *Not settled*: the settling time of `metrics.py` is infinite (the wing is not back in its "
            "band for good before the run ends; under continuous turbulence this is the rule rather than a fault). "
            "Intervals: Wilson score, 95 %."
        ),
        "",
        *summary_markdown(summary),
        "",
        "## Worst cases",
        "",
        "Each file in `worst/` reruns that single sample through the single-run simulator (first line):",
        "",
    ]
    for r in worst.itertuples(index=False):
        cmd = str(r.rerun_toml).splitlines()[0].lstrip("# ")
        lines.append(
            f"- {r.scenario} · `{r.controller}`: sample {r.sample}, settling {_fmt(float(r.settling_time_s))} s, "
            f"peak {float(r.peak_tip_m):.3f} m — `worst/{r.scenario}__{r.controller}.toml`: `{cmd}`"
        )
    lines += ["", "## Figures", ""]
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def write_sweep_outputs(result: Any, out_dir: Path | str) -> list[Path]:
    """Write the sweep directory (see the module docstring); staged, nothing half-written. Returns the files."""
    from cwstab.sweep.figures import cdf_figure, params_figure, worst_figure
    from cwstab.sweep.results import worst_rows

    out = Path(out_dir)
    table: pd.DataFrame = result.table
    summary: pd.DataFrame = result.summary
    meta = _meta(result)
    worst = worst_rows(table)
    names: list[str] = []
    with staged_dir(out) as stage:
        table.to_parquet(stage / PARQUET, engine="pyarrow", index=False, compression="zstd")
        summary.to_csv(stage / SUMMARY, index=False, float_format="%.6g")
        (stage / META).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        (stage / "worst").mkdir()
        for r in worst.itertuples(index=False):
            (stage / "worst" / f"{r.scenario}__{r.controller}.toml").write_text(str(r.rerun_toml), encoding="utf-8")
        figs: list[str] = []
        for sc in meta["scenarios"]:
            g = table[table["scenario"] == sc]
            for name, fig in (
                (f"cdf_settle_{sc}.png", cdf_figure(g, sc)),
                (f"settle_vs_params_{sc}.png", params_figure(g, sc, meta["spread"])),
                (f"worst_{sc}.png", worst_figure(result, worst[worst["scenario"] == sc], sc)),
            ):
                if fig is not None:
                    from cwstab.report.plots import save_figure

                    save_figure(fig, stage / name)
                    figs.append(name)
        (stage / MARKDOWN).write_text(sweep_markdown(meta, summary, worst, figs), encoding="utf-8")
        names = [p.relative_to(stage).as_posix() for p in sorted(stage.rglob("*")) if p.is_file()]
    return [out / n for n in names]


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
    from cwstab.sweep.results import SUMMARY_COLUMNS

    if tuple(summary.columns) != SUMMARY_COLUMNS:
        raise ReportError(f"{d / SUMMARY}: expected columns {', '.join(SUMMARY_COLUMNS)}")
    return SweepData(d, table, summary, meta)


def rerun_doc(text: str) -> dict[str, Any]:
    """A rerun file parsed (its [model] is the plant; the rest is a config)."""
    doc: dict[str, Any] = tomllib.loads(text)
    return doc


__all__ = ["SweepData", "read_sweep", "rerun_doc", "summary_markdown", "write_sweep_outputs"]
