"""``sweep.md`` and the summary table in Markdown (also used by the report's robustness section)."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd


def meta_dict(result: Any) -> dict[str, Any]:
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


def summary_lines(result: Any) -> list[str]:
    """What ``cwstab sweep`` prints: the run's size and speed, one line per scenario × controller."""
    run = result.run
    spec = run.spec
    out = [
        (
            f"{spec.ensemble.n} samples × {len(spec.scenarios)} scenarios × {len(spec.controllers)} controllers: "
            f"{run.steps:,} steps in {run.seconds:.1f} s ({run.steps / max(run.seconds, 1e-9):,.0f} steps/s, "
            f"{run.where})"
        )
    ]
    for r in result.summary.itertuples(index=False):
        unstable = (
            "not evaluated"
            if math.isnan(r.unstable_frac)
            else f"{100 * r.unstable_frac:.2f} % [{100 * r.unstable_lo95:.2f}, {100 * r.unstable_hi95:.2f}]"
        )
        out.append(
            f"  {r.scenario:<18} {r.controller:<18} settle p95 {_fmt(float(r.settle_p95_s))} s, "
            f"unstable {unstable}, not settled {100 * r.not_settled_frac:.1f} %"
        )
    return out
