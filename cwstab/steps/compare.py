"""The compare step: model + settings (or a design directory) → the comparison and its files."""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cwstab.artifacts.design_json import load_design
from cwstab.artifacts.model_toml import read_model_toml
from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import CompareResult, ProgressFn, prepare_controllers, run_compare, total_sim_seconds
from cwstab.compare.sensor_outputs import SensorComparison, write_sensor_outputs
from cwstab.compare.sensor_sets import sensor_sets
from cwstab.config import Settings, load_settings, with_tau_max
from cwstab.controllers.factory import check_controller_names
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError
from cwstab.fileio import check_output_path
from cwstab.model import RollModel
from cwstab.registry import PLANTS, names
from cwstab.simulate.scenarios import select_scenarios
from cwstab.steps.design import DESIGN_JSON
from cwstab.steps.inputs import load_model, plant_settings
from cwstab.validate import check_choice, check_int

MAX_WORKERS = 64
"""Largest ``--workers`` of ``cwstab compare`` (processes)."""


@dataclass(frozen=True)
class CompareRequest:
    """What to compare (the options of ``cwstab compare``).

    Attributes
    ----------
    model_path : Path or None
        model.toml of the design model (nominal wing when None); not with ``design_dir``.
    config : Path or None
        Settings TOML; with ``design_dir`` it must be the one the design was made with.
    delay : float or None
        Override of the model's Td, s; not with ``design_dir``.
    scenarios, controllers : sequence of str or None
        Subsets (all by default).
    plant : str or None
        A plant of :data:`cwstab.registry.PLANTS` instead of ``[sim] plant``.
    design_dir : Path or None
        A ``cwstab design`` output: simulate exactly the gains of its design.json, with its settings.
    out : Path or None
        Write the outputs here.
    workers : int or None
        Processes for the independent runs (see :func:`cwstab.compare.run.run_compare`).
    plant_model : Path or None
        model.toml whose ``[model]`` is the simulated plant (e.g. a ``cwstab sweep`` rerun file).
    limit : bool
        Also compute the physical limit per scenario (cwstab.limit) and the ratios to it; writes limit.csv.
    compiled : bool
        With ``design_dir``: the MPCs run as the design's exported C, compiled and loaded through
        ctypes (:mod:`cwstab.verify.ctypes_controller`); the PIDs stay Python (not exported to C).
    tau_max : float or None
        Override of the motor torque limit ``[wing] tau_max_Nm``, N·m; not with ``design_dir``.
    sensors : sequence of str or None
        Sensor sets (:mod:`cwstab.compare.sensor_sets`): run the comparison once per set and write
        sensor_metrics.csv and compare_sensors.png instead of the plain outputs; not with ``design_dir``
        or ``limit``. None: the config's ``[compare] sensors`` (when it has any; the option replaces them).
    """

    model_path: Path | None = None
    config: Path | None = None
    delay: float | None = None
    scenarios: Sequence[str] | None = None
    controllers: Sequence[str] | None = None
    plant: str | None = None
    design_dir: Path | None = None
    out: Path | None = None
    workers: int | None = None
    plant_model: Path | None = None
    limit: bool = False
    compiled: bool = False
    tau_max: float | None = None
    sensors: Sequence[str] | None = None


@dataclass(frozen=True, eq=False)
class CompareRun:
    """The comparison and the files written (empty without ``out``); with sensor sets, ``result`` is the first
    set's and ``sensors`` holds every set's."""

    result: CompareResult
    files: tuple[Path, ...]
    sensors: SensorComparison | None = None


def _same_settings(config: Path, designed: Settings, model: RollModel | None = None) -> bool:
    """Whether ``config`` gives the settings a design was made with: equal, or equal but for the IMU σ that the
    design took from its model's identified ``[noise]`` when the config leaves σ at its default (docs/design.md).

    The config's unset defaults that scale with the plant are resolved for the design's ``model`` first (default
    the nominal wing), as the design step resolved them (:func:`cwstab.design.defaults.apply_defaults`).
    """
    from cwstab.design.defaults import apply_defaults
    from cwstab.steps.design_noise import config_sets_sigma

    plant = RollModel.nominal() if model is None else model
    cfg = load_settings(config)
    if apply_defaults(plant, cfg).digest() == designed.digest():
        return True
    if config_sets_sigma(config):
        return False
    sigma = designed.noise.imu_sigma_deg
    same = dataclasses.replace(cfg, noise=dataclasses.replace(cfg.noise, imu_sigma_deg=sigma))
    return apply_defaults(plant, same).digest() == designed.digest()


def _inputs(req: CompareRequest) -> tuple[RollModel, Settings, EstimationMPCDesign | None, str | None]:
    """Design model, settings, the given design and its content hash (from the design dir or the options)."""
    if req.design_dir is None:  # the σ and the plant-scaled defaults, as cwstab design would choose them
        model, _ = load_model(req.model_path, req.delay)
        given = with_tau_max(load_settings(req.config), req.tau_max)
        return model, plant_settings(given, model, req.model_path, req.config)[0], None, None
    if req.model_path is not None or req.delay is not None:
        raise ConfigError("--design: the design directory fixes the model; drop --model/--delay")
    loaded = load_design(Path(req.design_dir) / DESIGN_JSON)
    if req.config is not None and not _same_settings(req.config, loaded.settings, loaded.design.model):
        raise ConfigError(
            f"{req.config}: settings differ from those {req.design_dir} was designed with "
            f"({loaded.settings.digest()}); drop --config or re-run cwstab design with it"
        )
    return loaded.design.model, loaded.settings, loaded.design, loaded.content_hash


def _sensor_specs(req: CompareRequest) -> tuple[Sequence[str] | None, str]:
    """The sensor sets to compare and what names them in an error: ``--sensors``, else the config's
    ``[compare] sensors`` (None: one comparison with the config's own sensors)."""
    if req.sensors is not None:
        return req.sensors, "--sensors"
    if req.config is not None:
        given = load_settings(req.config).compare.sensors
        if given:
            return given, f"{req.config}: compare.sensors"
    return None, "--sensors"


def compare_step(
    req: CompareRequest,
    progress: ProgressFn | None = None,
    on_total: Callable[[float], None] | None = None,
) -> CompareRun:
    """Validate the request, run the comparison, write its outputs when ``req.out`` is given.

    Parameters
    ----------
    req : CompareRequest
        What to compare.
    progress : callable, optional
        ``(simulated seconds done, label)`` as the runs progress.
    on_total : callable, optional
        Called once, before any simulation, with the simulated seconds the comparison will run.

    Raises
    ------
    ConfigError, ModelError, DesignError, ExportError
        Bad options, files or settings (all checked before any simulation).
    """
    if req.compiled and req.design_dir is None:
        raise ConfigError("--c: runs the exported C of a design directory; give --design DIR")
    if req.workers is not None:
        check_int("--workers", req.workers, low=1, high=MAX_WORKERS)
    if req.out is not None:
        inputs = [req.model_path, req.config, req.design_dir, req.plant_model]
        check_output_path("--out", req.out, inputs, directory=True)
    if req.tau_max is not None and req.design_dir is not None:
        raise ConfigError("--tau-max: not with --design (the design holds its τmax; give it to cwstab design)")
    sets, where = _sensor_specs(req)
    if sets is not None and (req.design_dir is not None or req.limit):
        what = "--design (a design fixes its observer; the sets are designed anew)" if req.design_dir else "--limit"
        raise ConfigError(f"{where}: not with {what}")
    model, settings, design, design_hash = _inputs(req)
    settings = with_tau_max(settings, req.tau_max)
    if req.plant is not None:
        plant = check_choice("--plant", req.plant, names(PLANTS))
        settings = dataclasses.replace(settings, sim=dataclasses.replace(settings.sim, plant=plant))
    chosen = select_scenarios(settings, list(req.scenarios) if req.scenarios else None, model=model)
    ctrl = check_controller_names(req.controllers, "--controller")
    plant_model = read_model_toml(req.plant_model) if req.plant_model is not None else None
    if sets is not None:
        req = dataclasses.replace(req, sensors=sets)
        picked = [s.name for s in chosen]
        return _sensor_step(req, model, settings, picked, ctrl, plant_model, progress, on_total, where)
    if on_total is not None:
        on_total(total_sim_seconds(chosen, ctrl, settings, model))
    with tempfile.TemporaryDirectory(prefix="cwstab-c-") as tmp:
        libs = None
        if req.compiled:
            from cwstab.verify.ctypes_controller import COMPILED_NAMES, compile_libraries

            c_names = [n for n in ctrl if n in COMPILED_NAMES]
            assert design is not None  # --c needs --design (checked above)
            assert design_hash is not None
            libs = compile_libraries(Path(req.design_dir or "."), c_names, Path(tmp), expect=(design, design_hash))
        result = run_compare(
            model,
            settings,
            [s.name for s in chosen],
            ctrl,
            progress=progress,
            workers=req.workers,
            design=design,
            design_hash=design_hash,
            plant_model=plant_model,
            limit=req.limit,
            design_dir=req.design_dir,
            c_libs=libs,
        )
    files = tuple(write_compare_outputs(result, req.out)) if req.out is not None else ()
    return CompareRun(result, files)


def _sensor_step(
    req: CompareRequest,
    model: RollModel,
    settings: Settings,
    scenarios: list[str],
    ctrl: list[str],
    plant_model: RollModel | None,
    progress: ProgressFn | None,
    on_total: Callable[[float], None] | None,
    where: str = "--sensors",
) -> CompareRun:
    """``compare --sensors``: every set validated, then :func:`run_compare` once per set, then the set's files."""
    sets = sensor_sets(list(req.sensors or ()), settings, model, where)
    chosen = select_scenarios(settings, scenarios, model=model)
    for s in sets:  # every set's controllers built (designed) before any simulation
        prepare_controllers(model, s.settings, ctrl, plant_model)
    if on_total is not None:
        on_total(len(sets) * len(ctrl) * sum(sc.duration_s for sc in chosen))
    results = tuple(
        run_compare(
            model,
            s.settings,
            scenarios,
            ctrl,
            progress=progress,
            workers=req.workers,
            plant_model=plant_model,
            with_study=False,
        )
        for s in sets
    )
    comp = SensorComparison(tuple(s.name for s in sets), tuple(s.settings for s in sets), results)
    files = tuple(write_sensor_outputs(comp, req.out)) if req.out is not None else ()
    return CompareRun(results[0], files, comp)
