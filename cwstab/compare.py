"""Compare controllers on scenarios: run every (scenario, controller) pair, compute metrics, write outputs.

:func:`run_compare` is what ``cwstab compare`` calls; :func:`write_compare_outputs` writes
``metrics.csv``, ``trajectories.csv``, one PNG per scenario and ``compare.md`` into a directory,
all staged and moved in only when complete.
"""

from __future__ import annotations

import concurrent.futures
import csv
import io
import math
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.base import Controller
from cwstab.controllers.factory import CONTROLLER_NAMES, build_controllers
from cwstab.fileio import staged_dir
from cwstab.metrics import METRIC_COLUMNS, Metrics, SettlingSpec, compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import Scenario, select_scenarios
from cwstab.torque_study import (
    MPC_NAMES,
    STUDY_R_TORQUE,
    STUDY_SCENARIO,
    TorqueStudy,
    study_csv,
    study_markdown,
    study_settings,
)

ProgressFn = Callable[[float, str], None]
"""Progress callback: (simulated seconds just completed, label of the current run)."""

METRICS_HEADER = ("scenario", "controller", *METRIC_COLUMNS)
"""Columns of ``metrics.csv``, exactly."""
TRAJ_HEADER = (
    "time_s",
    "scenario",
    "controller",
    "theta_rad",
    "tip_m",
    "tau_applied_Nm",
    "tau_w_true_Nm",
    "tau_w_est_Nm",
)
"""Columns of ``trajectories.csv``, exactly."""
TORQUE_LIMIT_SCENARIOS = ("step_25lb", "step_30lb")
"""The scenarios whose constrained-vs-clipped difference ``compare.md`` spells out."""


@dataclass(frozen=True, eq=False)
class CompareResult:
    """Every run of a comparison, with its metrics.

    Attributes
    ----------
    scenarios : tuple of Scenario
        In run order.
    controllers : tuple of str
        Controller names, in run order.
    runs : dict (scenario, controller) → SimResult
    metrics : dict (scenario, controller) → Metrics
    plant : str
        Plant kind (``"simple"`` or ``"motors"``).
    model, plant_model : RollModel
        The controllers' design model and the simulated plant's parameters.
    """

    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...]
    runs: dict[tuple[str, str], SimResult] = field(repr=False)
    metrics: dict[tuple[str, str], Metrics]
    plant: str
    model: RollModel
    plant_model: RollModel
    study: TorqueStudy | None = None
    """The torque-limit tuning study, when its scenario and both MPCs were run."""

    def rows(self) -> list[dict[str, str | float | int]]:
        """One ``metrics.csv`` row per (scenario, controller), in run order."""
        out: list[dict[str, str | float | int]] = []
        for sc in self.scenarios:
            for c in self.controllers:
                out.append({"scenario": sc.name, "controller": c, **self.metrics[(sc.name, c)].row()})
        return out


def total_sim_seconds(scenarios: Sequence[Scenario], controllers: Sequence[str], settings: Settings) -> float:
    """Simulated seconds a comparison runs, the torque-limit study included (the progress bar's total)."""
    total = len(controllers) * sum(sc.duration_s for sc in scenarios)
    study = next((sc for sc in scenarios if sc.name == STUDY_SCENARIO), None)
    if study is not None and all(c in controllers for c in MPC_NAMES):
        extra = [r for r in STUDY_R_TORQUE if not math.isclose(r, settings.mpc.r_torque)]
        total += len(extra) * len(MPC_NAMES) * study.duration_s
    return total


def run_compare(
    model: RollModel,
    settings: Settings,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    progress: ProgressFn | None = None,
    plant_model: RollModel | None = None,
    settling: SettlingSpec | None = None,
    workers: int | None = None,
) -> CompareResult:
    """Run each controller on each scenario and compute the metrics.

    Parameters
    ----------
    model : RollModel
        Design model of the controllers.
    settings : Settings
        All settings (``sim.plant`` selects the plant; ``scenarios`` adds config scenarios).
    scenarios : sequence of str, optional
        Scenario names; all (built-in + config) by default. Unknown → ConfigError listing the known.
    controllers : sequence of str, optional
        Subset of ``pid, mpc_unconstrained, mpc_constrained``; all by default.
    progress : callable, optional
        See :data:`ProgressFn`; called once per finished run when the runs are spread over processes.
    plant_model : RollModel, optional
        The plant's parameters (model mismatch); the design model by default.
    settling : SettlingSpec, optional
        Settling-band parameters.
    workers : int, optional
        Processes the independent runs are spread over; default: the CPUs this process may use
        (at most 4). 1 runs everything in this process. Each run is timed in its own process, so
        the per-step compute times are those of one core.
    """
    chosen = select_scenarios(settings, list(scenarios) if scenarios else None)
    names = list(controllers) if controllers else list(CONTROLLER_NAMES)
    build_controllers(model, settings, names)  # validate names and the design before any work
    pm = plant_model or model
    tasks: list[_Task] = [(model, settings, sc, name, pm, settling) for sc in chosen for name in names]
    sc_study = next((sc for sc in chosen if sc.name == STUDY_SCENARIO), None)
    study_variants: list[tuple[float, Settings]] = []
    if sc_study is not None and all(c in names for c in MPC_NAMES):
        study_variants = study_settings(settings)
        tasks += [(model, s, sc_study, name, pm, settling) for _, s in study_variants for name in MPC_NAMES]
    results = _execute(tasks, progress, workers)
    runs: dict[tuple[str, str], SimResult] = {}
    metrics: dict[tuple[str, str], Metrics] = {}
    n_main = len(chosen) * len(names)
    for (_, _, sc, name, _, _), (res, met) in zip(tasks[:n_main], results[:n_main], strict=True):
        runs[(sc.name, name)] = res
        metrics[(sc.name, name)] = met
    study = None
    if sc_study is not None and all(c in names for c in MPC_NAMES):
        extra = iter(results[n_main:])
        study_metrics = {(settings.mpc.r_torque, c): metrics[(sc_study.name, c)] for c in MPC_NAMES}
        for r, _ in study_variants:
            for c in MPC_NAMES:
                study_metrics[(r, c)] = next(extra)[1]
        r_values = (settings.mpc.r_torque, *(r for r, _ in study_variants))
        study = TorqueStudy(scenario=sc_study.name, r_values=r_values, metrics=study_metrics)
    return CompareResult(
        scenarios=tuple(chosen),
        controllers=tuple(names),
        runs=runs,
        metrics=metrics,
        plant=settings.sim.plant,
        model=model,
        plant_model=pm,
        study=study,
    )


_Task = tuple[RollModel, Settings, Scenario, str, RollModel, SettlingSpec | None]
_CACHE: dict[tuple[object, ...], Controller] = {}


def _run_task(task: _Task, progress: Callable[[int], None] | None = None) -> tuple[SimResult, Metrics]:
    """One (scenario, controller) run; controllers are built once per process and settings."""
    model, settings, sc, name, pm, settling = task
    key = (model, pm, settings.digest(), name)
    ctrl = _CACHE.get(key)
    if ctrl is None:
        ctrl = _CACHE[key] = build_controllers(model, settings, [name])[name]
    res = simulate(ctrl, make_plant(pm, settings, ctrl.Ts), sc, settings, progress=progress)
    return res, compute_metrics(res, settling)


def _execute(tasks: list[_Task], progress: ProgressFn | None, workers: int | None) -> list[tuple[SimResult, Metrics]]:
    """Run the tasks, in order, in this process or spread over a process pool."""
    n = workers if workers is not None else min(4, len(os.sched_getaffinity(0)))
    n = max(1, min(n, len(tasks)))
    if n == 1:
        out = []
        for t in tasks:
            _, _, sc, name, _, _ = t
            cb = _seconds_callback(progress, f"{sc.name} · {name}", t[1].mpc.Ts, sc.duration_s) if progress else None
            out.append(_run_task(t, cb))
        return out
    # fork: the workers inherit the imported modules (a spawned worker would re-import cvxpy); Python 3.12+
    # warns about fork in a threaded process, so there the fork server is used
    ctx = multiprocessing.get_context("fork" if sys.version_info < (3, 12) else "forkserver")
    with concurrent.futures.ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
        futures = [pool.submit(_run_task, t) for t in tasks]
        if progress is not None:
            for t, fut in zip(tasks, futures, strict=True):
                fut.result()
                progress(t[2].duration_s, f"{t[2].name} · {t[3]}")
        return [f.result() for f in futures]


def _seconds_callback(progress: ProgressFn, label: str, Ts: float, duration: float) -> Callable[[int], None]:
    """Turn simulate()'s sample counts into simulated seconds (capped at the scenario duration)."""
    done = [0.0]

    def cb(n: int) -> None:
        step = min(n * Ts, duration - done[0])
        done[0] += step
        progress(step, label)

    return cb


def _fmt(v: object) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.6g}"
    return str(v)


def metrics_csv(result: CompareResult) -> str:
    """``metrics.csv`` text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(METRICS_HEADER)
    for row in result.rows():
        w.writerow([_fmt(row[c]) for c in METRICS_HEADER])
    return buf.getvalue()


def trajectories_csv(result: CompareResult) -> str:
    """``trajectories.csv`` text (long format, one row per sample per run)."""
    buf = io.StringIO()
    buf.write(",".join(TRAJ_HEADER) + "\n")
    for (sc, c), r in result.runs.items():
        cols = np.column_stack([r.t, r.theta, r.tip, r.tau_applied, r.tau_w, r.tau_w_hat])
        for row in cols:
            t, th, tip, ta, tw, twh = (float(x) for x in row)
            est = "" if math.isnan(twh) else f"{twh:.9g}"
            buf.write(f"{t:.3f},{sc},{c},{th:.9g},{tip:.9g},{ta:.9g},{tw:.9g},{est}\n")
    return buf.getvalue()


def _md_num(v: float | int, digits: int = 3) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "did not settle"
    if isinstance(v, float) and math.isnan(v):
        return "—"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def torque_limit_paragraph(result: CompareResult, scenario: str) -> str:
    """A short paragraph: by how much the constrained MPC beats the clipped unconstrained one."""
    key_c, key_u = (scenario, "mpc_constrained"), (scenario, "mpc_unconstrained")
    if key_c not in result.metrics or key_u not in result.metrics:
        return ""
    mc, mu = result.metrics[key_c], result.metrics[key_u]

    def rel(a: float, b: float) -> str:
        if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            return "n/a"
        return f"{100.0 * (b - a) / b:+.1f} %"

    sat = max(mc.saturated_frac, mu.saturated_frac)
    binds = "binds" if sat > 0 else "does not bind"
    tau_max = result.runs[key_c].tau_max
    return (
        f"**Torque limit ({scenario}).** The ±{tau_max:.0f} N·m limit {binds} (saturated samples: "
        f"constrained {100 * mc.saturated_frac:.1f} %, unconstrained {100 * mu.saturated_frac:.1f} %). "
        "Constrained MPC vs the clipped unconstrained MPC (positive = constrained better): "
        f"peak wingtip displacement {mc.peak_tip_m:.3f} m vs {mu.peak_tip_m:.3f} m "
        f"({rel(mc.peak_tip_m, mu.peak_tip_m)}), "
        f"IAE {mc.iae_m_s:.3f} vs {mu.iae_m_s:.3f} m·s ({rel(mc.iae_m_s, mu.iae_m_s)}), "
        f"settling time {_md_num(mc.settling_time_s)} s vs {_md_num(mu.settling_time_s)} s "
        f"({rel(mc.settling_time_s, mu.settling_time_s)})."
    )


def figure_name(scenario: str) -> str:
    """File name of a scenario's figure."""
    return f"compare_{scenario}.png"


def compare_markdown(result: CompareResult) -> str:
    """``compare.md``: settings summary, the metrics table, the torque-limit paragraph and figures."""
    pm, dm = result.plant_model, result.model
    plant_td = f"{pm.Td:g} s" if pm.Td is not None else "n/a"
    plant_line = (
        f"Plant: `{result.plant}` (J = {pm.J:g} kg·m², K = {pm.K:g} N·m/rad, B = {pm.B:g} N·m·s/rad, "
        f"Td = {plant_td}); controllers designed on J = {dm.J:g}, K = {dm.K:g}, B = {dm.B:g}, "
        f"Td = {dm.Td} s."
    )
    settle_line = (
        "Settling: the true wingtip displacement is back inside max(5 % of the peak after each disturbance "
        "edge, the IMU noise σ at the wingtip, 1 mm) for good (≥ 1 s before the next edge); the worst edge "
        "is shown."
    )
    head = ["# Controller comparison", "", plant_line, "", settle_line, ""]
    cols = [
        "scenario",
        "controller",
        "settling (s)",
        "peak tip (m)",
        "IAE (m·s)",
        "RMS tip (m)",
        "max \\|τ\\| (N·m)",
        "saturated",
        "QP fallbacks",
        "step median (ms)",
        "step p99 (ms)",
    ]
    table = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in result.rows():
        cells = [str(row["scenario"]), f"`{row['controller']}`"]
        cells += [_md_num(row[c]) for c in METRIC_COLUMNS[:5]]  # type: ignore[arg-type]
        cells.append(f"{100 * float(row['saturated_frac']):.1f} %")
        cells.append(str(row["qp_fallbacks"]))
        cells += [f"{float(row[c]):.3f}" for c in ("step_ms_median", "step_ms_p99")]
        table.append("| " + " | ".join(cells) + " |")
    body = [*head, *table, ""]
    for scenario in TORQUE_LIMIT_SCENARIOS:
        para = torque_limit_paragraph(result, scenario)
        if para:
            body += [para, ""]
    if result.study is not None:
        body += [study_markdown(result.study)]
    body += ["## Figures", ""]
    for sc in result.scenarios:
        body += [f"### {sc.name}", "", sc.description, "", f"![{sc.name}]({figure_name(sc.name)})", ""]
    return "\n".join(body)


def write_compare_outputs(result: CompareResult, out_dir: Path | str) -> list[Path]:
    """Write metrics.csv, trajectories.csv, one PNG per scenario and compare.md into ``out_dir``.

    All files are staged and moved in only when every one is complete (nothing half-written).
    Returns the final paths.
    """
    from cwstab.report.plots import compare_figure, save_figure

    out = Path(out_dir)
    names = ["metrics.csv", "trajectories.csv"]
    with staged_dir(out) as stage:
        (stage / "metrics.csv").write_text(metrics_csv(result), encoding="utf-8")
        (stage / "trajectories.csv").write_text(trajectories_csv(result), encoding="utf-8")
        for sc in result.scenarios:
            runs = {c: result.runs[(sc.name, c)] for c in result.controllers}
            fig = compare_figure(runs, title=f"{sc.name}: {sc.description}")
            save_figure(fig, stage / figure_name(sc.name))
            names.append(figure_name(sc.name))
        if result.study is not None:
            (stage / "torque_study.csv").write_text(study_csv(result.study), encoding="utf-8")
            names.append("torque_study.csv")
        (stage / "compare.md").write_text(compare_markdown(result), encoding="utf-8")
        names.append("compare.md")
    return [out / n for n in names]


__all__ = [
    "CONTROLLER_NAMES",
    "METRICS_HEADER",
    "TRAJ_HEADER",
    "CompareResult",
    "run_compare",
    "write_compare_outputs",
]
