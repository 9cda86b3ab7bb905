"""Compare controllers on scenarios: run every (scenario, controller) pair and compute the metrics.

:func:`run_compare` is the orchestration (a process pool over the independent runs); the files are
written by :mod:`cwstab.compare.outputs`, the Markdown page by :mod:`cwstab.compare.page`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cwstab.artifacts.metrics_csv import MetricsRecord
from cwstab.compare.pool import run_in_pool
from cwstab.config import Settings
from cwstab.controllers.base import Controller
from cwstab.controllers.factory import build_controllers, check_controller_names, controllers_from_design
from cwstab.controllers.registry import controller_spec
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.limit import LimitResult, limit_ratios, scenario_limit
from cwstab.metrics import Metrics, SettlingSpec, compute_metrics, plant_settling
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import NO_FAULTS, Scenario, select_scenarios
from cwstab.torque_study import MPC_NAMES, TorqueStudy, reference_weight, study_scenario, study_settings

ProgressFn = Callable[[float, str], None]
"""Progress callback: (simulated seconds just completed, label of the current run)."""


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

    design_hash: str | None = None
    """Content hash of the design.json whose gains were simulated (``--design``), else None."""
    limits: tuple[LimitResult, ...] = ()
    """The physical limit of each scenario on the plant (``run_compare(limit=True)``; cwstab.limit)."""

    def ratios(self) -> dict[tuple[str, str], tuple[float, float]]:
        """(scenario, controller) → (settle, peak) as a ratio to the limit; empty without limits."""
        rows = [{"scenario": s, "controller": c, **m.row()} for s, c, m in self.rows()]
        return limit_ratios(rows, self.limits) if self.limits else {}

    def rows(self) -> list[tuple[str, str, Metrics]]:
        """``(scenario, controller, Metrics)`` per run, in run order (the rows of ``metrics.csv``)."""
        return [(sc.name, c, self.metrics[(sc.name, c)]) for sc in self.scenarios for c in self.controllers]

    def records(self) -> list[MetricsRecord]:
        """The rows as :class:`~cwstab.artifacts.metrics_csv.MetricsRecord` (what the tables render)."""
        return [MetricsRecord.from_metrics(sc, c, m) for sc, c, m in self.rows()]


def total_sim_seconds(
    scenarios: Sequence[Scenario], controllers: Sequence[str], settings: Settings, model: RollModel | None = None
) -> float:
    """Simulated seconds a comparison runs, the torque-limit study of ``model`` included (the progress bar's total)."""
    total = len(controllers) * sum(sc.duration_s for sc in scenarios)
    study = next((sc for sc in scenarios if sc.name == study_scenario(model)), None)
    if study is not None and all(c in controllers for c in MPC_NAMES):
        total += len(study_settings(settings, model)) * len(MPC_NAMES) * study.duration_s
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
    design: EstimationMPCDesign | None = None,
    design_hash: str | None = None,
    limit: bool = False,
    design_dir: Path | None = None,
    c_libs: Mapping[str, Path] | None = None,
    with_study: bool = True,
) -> CompareResult:
    """Run each controller on each scenario and compute the metrics.

    Parameters
    ----------
    model : RollModel
        Design model of the controllers.
    settings : Settings
        All settings (``sim.plant`` selects the plant; ``scenarios`` adds config scenarios).
    scenarios : sequence of str, optional
        Scenario names; by default the model's defaults (the wing's lb set on the paper's wing, else the
        τmax-relative set: :mod:`cwstab.simulate.plant_scenarios`) + config. Unknown → ConfigError listing the known.
    controllers : sequence of str, optional
        Subset of ``pid, mpc_unconstrained, mpc_constrained``; all by default.
    progress : callable, optional
        See :data:`ProgressFn`; called once per finished run when the runs are spread over processes.
    plant_model : RollModel, optional
        The plant's parameters (model mismatch); the design model by default.
    settling : SettlingSpec, optional
        Settling-band parameters; by default scaled with the design model (:func:`cwstab.metrics.plant_settling`).
    workers : int, optional
        Processes the independent runs are spread over; default: the CPUs this process may use
        (at most 4). 1 runs everything in this process. The runs are submitted longest first
        (:mod:`cwstab.compare.pool`), each worker uses one BLAS thread, and the results are the same
        bit for bit whatever the number (the per-step wall times aside). Each run is timed in its own
        process, so the per-step compute times are those of one core.
    design : EstimationMPCDesign, optional
        Run exactly these gains (read from a design.json) instead of designing from ``model``;
        ``model`` is then the design's model. The torque-limit study's other input weights are
        designed from ``settings`` as always.
    design_hash : str, optional
        The design.json content hash, recorded in the result.
    limit : bool
        Also compute the physical limit of each scenario on the plant (reaction 0; about 1 s per scenario).
    design_dir : Path, optional
        The design directory ``design`` was read from (passed to the controller builders).
    c_libs : mapping of str to Path, optional
        With ``design``: these controllers run as the compiled C of the design directory (libraries
        from :func:`cwstab.verify.ctypes_controller.compile_libraries`, loaded in each process).
    with_study : bool
        Run the torque-limit tuning study when its scenario and both MPCs are run (False: never).
    """
    chosen = select_scenarios(settings, list(scenarios) if scenarios else None, model=model)
    names = check_controller_names(controllers)
    settling = settling or plant_settling(model, settings)  # the band of the design model's plant
    given = None if design is None else (design, design_dir)
    libs = tuple(sorted((k, str(v)) for k, v in (c_libs or {}).items())) or None
    pm = plant_model or model
    tasks: list[_Task] = [(model, settings, sc, name, pm, settling, given, libs) for sc in chosen for name in names]
    sc_study = next((sc for sc in chosen if with_study and sc.name == study_scenario(model)), None)
    study_variants: list[tuple[float, Settings]] = []
    if sc_study is not None and all(c in names for c in MPC_NAMES):
        study_variants = study_settings(settings, model)
        tasks += [(model, s, sc_study, name, pm, settling, None, None) for _, s in study_variants for name in MPC_NAMES]
    for t in tasks:  # validate the design before any work; forked workers inherit the built controllers
        _controller(t)
    results = _execute(tasks, progress, workers)
    runs: dict[tuple[str, str], SimResult] = {}
    metrics: dict[tuple[str, str], Metrics] = {}
    n_main = len(chosen) * len(names)
    for (_, _, sc, name, _, _, _, _), (res, met) in zip(tasks[:n_main], results[:n_main], strict=True):
        runs[(sc.name, name)] = res
        metrics[(sc.name, name)] = met
    _warn_beyond_sense(chosen, metrics, settings)
    study = None
    if sc_study is not None and all(c in names for c in MPC_NAMES):
        extra = iter(results[n_main:])
        study_metrics = {(settings.mpc.r_torque, c): metrics[(sc_study.name, c)] for c in MPC_NAMES}
        for r, _ in study_variants:
            for c in MPC_NAMES:
                study_metrics[(r, c)] = next(extra)[1]
        r_values = (settings.mpc.r_torque, *(r for r, _ in study_variants))
        ref = reference_weight(model, settings)
        study = TorqueStudy(sc_study.name, r_values, study_metrics, r_ref=ref, tau_max_Nm=settings.wing.tau_max_Nm)
    return CompareResult(
        scenarios=tuple(chosen),
        controllers=tuple(names),
        runs=runs,
        metrics=metrics,
        plant=settings.sim.plant,
        model=model,
        plant_model=pm,
        study=study,
        design_hash=design_hash,
        limits=tuple(scenario_limit(pm, settings, sc, 0.0, settling) for sc in chosen) if limit else (),
    )


def prepare_controllers(
    model: RollModel, settings: Settings, controllers: Sequence[str], plant_model: RollModel | None = None
) -> None:
    """Build (design) the controllers :func:`run_compare` of these arguments will run, into this process's cache:
    a bad setting raises here, before any simulation (``compare --sensors`` checks every set first)."""
    pm = plant_model or model
    for name in check_controller_names(controllers):
        key = (model, pm, settings.digest(), name, None, None)
        if key not in _CACHE:
            _CACHE[key] = _controllers(model, settings, None, [name])[name]


def _warn_beyond_sense(chosen: Sequence[Scenario], metrics: Mapping[tuple[str, str], Metrics], s: Settings) -> None:
    """Warn (one line each, the CLI prints them) of results no plant can mean: a tip peak beyond a 90° roll of
    the wing (arm·π/2; the small-angle model is meaningless there), and true readings that the sensor gate
    rejected in a run whose scenario injects no sensor fault (its bounds are too tight for this plant)."""
    far = s.wing.arm_m * math.pi / 2
    for sc in chosen:
        for (name_sc, ctrl), m in metrics.items():
            if name_sc != sc.name:
                continue
            if math.isfinite(m.peak_tip_m) and m.peak_tip_m > far:
                warnings.warn(
                    f"{sc.name} · {ctrl}: peak tip {m.peak_tip_m:.3g} m is beyond a 90° roll (arm·π/2 = {far:.3g} m): "
                    "the small-angle model says nothing there; the scenario is too strong for this plant and τmax",
                    RuntimeWarning,
                    stacklevel=3,
                )
            if sc.sensor == NO_FAULTS and m.rejected_samples > 0:
                warnings.warn(
                    f"{sc.name} · {ctrl}: the sensor gate rejected {m.rejected_samples} readings of a run without "
                    "sensor faults: its bounds are too tight for this plant (raise [safety] innovation_gate_floor_rad "
                    "or innovation_gate_sigma, or check [noise] imu_sigma_deg against the identified noise)",
                    RuntimeWarning,
                    stacklevel=3,
                )


_Given = tuple[EstimationMPCDesign, Path | None] | None
"""A given design and the directory it was read from, or None (design from the model and settings)."""
_Libs = tuple[tuple[str, str], ...] | None
"""(controller name, compiled library path) pairs of controllers that run as the design's C, or None."""
_Task = tuple[RollModel, Settings, Scenario, str, RollModel, SettlingSpec | None, _Given, _Libs]
_CACHE: dict[tuple[object, ...], Controller] = {}


def _controllers(
    model: RollModel, settings: Settings, given: _Given, names: list[str], libs: _Libs = None
) -> dict[str, Controller]:
    if given is None:
        return build_controllers(model, settings, names)
    design, design_dir = given
    out = controllers_from_design(design, settings, names, design_dir)
    for name, lib in libs or ():
        if name in out:  # the exported C of the design directory, through ctypes
            from cwstab.verify.ctypes_controller import CompiledController

            out[name] = CompiledController(Path(lib), design, name=name)
    return out


def _controller(task: _Task) -> Controller:
    """The task's controller, built once per process and (model, settings or design, name)."""
    model, settings, _, name, pm, _, given, libs = task
    key = (model, pm, settings.digest(), name, None if given is None else (given[0].fingerprint(), given[1]), libs)
    ctrl = _CACHE.get(key)
    if ctrl is None:
        ctrl = _CACHE[key] = _controllers(model, settings, given, [name], libs)[name]
    return ctrl


def _run_task(task: _Task, progress: Callable[[int], None] | None = None) -> tuple[SimResult, Metrics]:
    """One (scenario, controller) run (the controller from :func:`_controller`)."""
    _, settings, sc, _, pm, settling, _, _ = task
    ctrl = _controller(task)
    res = simulate(ctrl, make_plant(pm, settings, ctrl.Ts), sc, settings, progress=progress)
    return res, compute_metrics(res, settling)


def _execute(tasks: list[_Task], progress: ProgressFn | None, workers: int | None) -> list[tuple[SimResult, Metrics]]:
    """Run the tasks, in this process or spread over a process pool; results in task order either way.

    Both ways run BLAS on one thread (threadpoolctl), so the results are the same bit for bit.
    """
    from threadpoolctl import threadpool_limits

    n = workers if workers is not None else min(4, len(os.sched_getaffinity(0)))
    n = max(1, min(n, len(tasks)))
    if n == 1:
        out = []
        with threadpool_limits(limits=1):
            for t in tasks:
                _, settings, sc, name, _, _, _, _ = t
                label = f"{sc.name} · {name}"
                cb = _seconds_callback(progress, label, settings.mpc.Ts, sc.duration_s) if progress else None
                out.append(_run_task(t, cb))
        return out

    def done(i: int) -> None:
        if progress is not None:
            progress(tasks[i][2].duration_s, f"{tasks[i][2].name} · {tasks[i][3]}")

    return run_in_pool(_run_task, tasks, n, _task_cost, done)


def _task_cost(task: _Task) -> float:
    """Estimated cost of a run (simulated seconds × a per-controller factor), to submit the longest first.

    Only the order matters. The constrained MPC solves a QP each step: through cvxpy (the reference
    path) a default-compare run took 1.4–3.2 s CPU against at most 0.05 s for the other controllers
    (measured serially on the 2-core machine), hence the factor 40; DAQP is much faster (factor 3, a guess).
    """
    _, settings, sc, name, _, _, _, _ = task
    spec = controller_spec(name)
    if spec is None or not spec.qp:
        return sc.duration_s
    return sc.duration_s * (40.0 if settings.mpc.qp_backend == "cvxpy" else 3.0)


def _seconds_callback(progress: ProgressFn, label: str, Ts: float, duration: float) -> Callable[[int], None]:
    """Turn simulate()'s sample counts into simulated seconds (capped at the scenario duration)."""
    done = [0.0]

    def cb(n: int) -> None:
        step = min(n * Ts, duration - done[0])
        done[0] += step
        progress(step, label)

    return cb
