"""The front door for Python and notebooks: logs → model → design → simulation → comparison.

``import cwstab`` makes these available lazily (nothing heavy is imported until a name is used)::

    ident = cwstab.identify(["data/weight_test.csv", "data/motor_steps.csv"])   # IdentifiedModel
    d = cwstab.design(ident)                                                    # Design
    run = cwstab.simulate(d, "step_15lb", "mpc_unconstrained")                  # SimResult
    result = cwstab.compare(d, ["step_15lb"])                                   # CompareResult
    fig = cwstab.compare_figure(result, "step_15lb")                            # matplotlib Figure
    sys = d.closed_loop()                                                       # control.StateSpace

Each function is a thin layer over what the command line runs (:mod:`cwstab.steps` and the library
functions they call): ``identify`` is :func:`cwstab.steps.identify.identify_step`, ``design`` is
:func:`cwstab.steps.design.design_step` when it writes a directory and otherwise the same three calls
(design model with the ``Td_eff = Td + Tm`` rule, :func:`~cwstab.design.bundle.design_estimation_mpc`,
:func:`~cwstab.design.review.review_design`), ``simulate`` and ``compare`` are
:func:`cwstab.compare.run.run_compare` on exactly the design's gains. The results are the library's
frozen dataclasses; the only new type is :class:`Design`, the design with its review and settings.
Errors are :class:`cwstab.errors.CwstabError` subclasses with the CLI's one-line messages.

The four verbs share their names with subpackages (``cwstab.identify`` is also the identification
package): ``cwstab/__init__.py`` makes those four modules callable, forwarding a call to the function
here (``from cwstab.api import design`` is the same function, for a type checker).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control
from matplotlib.figure import Figure

from cwstab.artifacts.design_json import design_to_json
from cwstab.artifacts.design_json import load_design as _load_design_json
from cwstab.artifacts.model_toml import design_model, read_model_toml
from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import CompareResult, run_compare
from cwstab.config import Settings, load_settings
from cwstab.controllers.registry import role_name
from cwstab.design import statespace
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.defaults import apply_defaults, review_grid
from cwstab.design.review import DesignReview, review_design
from cwstab.errors import ConfigError, ModelError
from cwstab.identify.result import IdentResult, IdentSettings
from cwstab.metrics import METRIC_COLUMNS
from cwstab.model import RollModel
from cwstab.plotting import compare_figure as _compare_figure
from cwstab.simulate.closed_loop import SimResult
from cwstab.steps.design import DESIGN_JSON, design_inputs, design_step
from cwstab.steps.identify import identify_step
from cwstab.steps.inputs import load_model
from cwstab.ulog import UlogOptions

__all__ = [
    "CompareResult",
    "Design",
    "IdentSettings",
    "IdentifiedModel",
    "RollModel",
    "Settings",
    "SimResult",
    "compare",
    "compare_figure",
    "design",
    "identify",
    "load_design",
    "metrics_table",
    "simulate",
]

IdentifiedModel = IdentResult
"""What :func:`identify` returns: :class:`cwstab.identify.result.IdentResult` (``.model``, ``.params``, ``.fits``)."""

ModelLike = IdentResult | RollModel | Path | str | None
"""A model: identified, a :class:`RollModel`, a model.toml path, or None (the nominal wing)."""

CLOSED_LOOP_INPUTS = ("tau_w",)
"""Input of :meth:`Design.closed_loop`: the wind torque, N·m."""
CLOSED_LOOP_OUTPUTS = ("theta", "tau_m")
"""Outputs of :meth:`Design.closed_loop`: the roll angle, rad, and the motor torque command, N·m."""


@dataclass(frozen=True, eq=False)
class Design:
    """A designed observer + MPC, its review and the settings it was made with.

    Attributes
    ----------
    bundle : EstimationMPCDesign
        Every gain and matrix the controllers run (discrete model, observer, MPC, QP, sensor gate).
    review : DesignReview
        The design review: loop eigenvalues, gain and delay margins, robustness grid, warnings.
    settings : Settings
        The settings of the design (the PID's gains, the scenarios and the plant come from here too).
    source : str
        Where the model came from (path and SHA-256, or a description), with any change made to it.
    content_hash : str
        design.json's content hash of this design (the same as a ``cwstab design`` of it writes).
    files : tuple of Path
        The files written (``design(..., out=DIR)``), else empty.

    Examples
    --------
    >>> import cwstab
    >>> d = cwstab.design()                          # the nominal wing, default settings
    >>> d.review.stable, round(d.Ts, 3), d.model.Td
    (True, 0.1, 1.0)
    """

    bundle: EstimationMPCDesign
    review: DesignReview
    settings: Settings
    source: str
    content_hash: str
    files: tuple[Path, ...] = ()

    @property
    def model(self) -> RollModel:
        """The design model (``Td`` is the effective delay ``Td + Tm``)."""
        return self.bundle.model

    @property
    def Ts(self) -> float:
        """Sample time of the observer and the MPC, s."""
        return self.bundle.Ts

    def closed_loop(self) -> control.StateSpace:
        """The nominal closed loop as a discrete :class:`control.StateSpace` (``dt = Ts``).

        Plant, motor delay chain, observer, wind low-pass and the unconstrained MPC (no saturation):
        the loop the review's eigenvalues are of (:func:`cwstab.design.statespace.closed_loop`).

        Returns
        -------
        control.StateSpace
            Input ``tau_w`` (wind torque, N·m); outputs ``theta`` (roll angle, rad) and ``tau_m``
            (motor torque command, N·m).

        Examples
        --------
        >>> import cwstab, numpy as np
        >>> sys = cwstab.design().closed_loop()
        >>> sys.input_labels, sys.output_labels
        (['tau_w'], ['theta', 'tau_m'])
        >>> bool(np.abs(sys.poles()).max() < 1)       # stable
        True
        >>> np.round(sys.dcgain().ravel(), 9) + 0.0     # a steady wind: no roll, cancelled by the motors
        array([ 0., -1.])
        """
        sys = statespace.closed_loop(self.bundle)
        return _named(sys, CLOSED_LOOP_INPUTS, CLOSED_LOOP_OUTPUTS, "closed_loop")

    def controller(self) -> control.StateSpace:
        """The unconstrained controller alone: input ``theta`` (rad), output ``tau_m`` (N·m); ``dt = Ts``.

        Examples
        --------
        >>> import cwstab
        >>> c = cwstab.design().controller()
        >>> c.input_labels, c.output_labels
        (['theta'], ['tau_m'])
        """
        return _named(statespace.controller(self.bundle), ("theta",), ("tau_m",), "controller")

    def plant(self) -> control.StateSpace:
        """The design model with its delay: input ``tau_m`` (N·m), output ``theta`` (rad); ``dt = Ts``.

        Examples
        --------
        >>> import cwstab
        >>> p = cwstab.design().plant()
        >>> p.input_labels, p.output_labels, p.nstates    # θ, θ' and the 10 delayed commands of Td = 1 s
        (['tau_m'], ['theta'], 12)
        """
        return _named(statespace.plant(self.bundle), ("tau_m",), ("theta",), "plant")

    def loop_gain(self) -> control.StateSpace:
        """``L(z) = −C(z) P(z)``, the loop broken at the plant input: input and output ``tau_m`` (N·m).

        ``control.stability_margins(L, returnall=True)`` finds the review's upper gain margin
        (``review.gain_margin_up``); python-control warns that L's polynomial form is ill-conditioned.

        Examples
        --------
        >>> import cwstab
        >>> d = cwstab.design()
        >>> L = d.loop_gain()
        >>> L.input_labels, L.output_labels, L.nstates == d.plant().nstates + d.controller().nstates
        (['tau_m'], ['tau_m'], True)
        """
        return _named(statespace.loop_gain(self.bundle), ("tau_m",), ("tau_m",), "loop_gain")


def _named(sys: Any, inputs: Sequence[str], outputs: Sequence[str], name: str) -> control.StateSpace:
    """``sys`` with its signals named (python-control's ``input_labels`` / ``output_labels``)."""
    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=list(inputs), outputs=list(outputs), name=name)


def identify(
    logs: Sequence[Path | str] | Path | str,
    *,
    validate: Sequence[Path | str] = (),
    settings: IdentSettings | None = None,
    out: Path | str | None = None,
    report: Path | str | None = None,
    columns: Mapping[str, str] | None = None,
    resample: bool = False,
    ulog: UlogOptions | None = None,
) -> IdentResult:
    """Identify J, K, B and Td (and the motor lag Tm where the data supports it) from test logs.

    The same as ``cwstab identify LOGS --validate ... --out ... --report ...``
    (:func:`cwstab.steps.identify.identify_step`).

    Parameters
    ----------
    logs : path or sequence of paths
        CSV logs (``time_s``, ``roll_rad`` or ``roll_deg``, ``motor_torque_Nm`` or ``weight_lb`` /
        ``weight_kg``) or PX4 ``.ulg`` files.
    validate : sequence of paths
        Held-out logs the fit is validated on (not fitted).
    settings : IdentSettings, optional
        Method, fixed delay, bootstrap, initial-state handling, ... (defaults: ``IdentSettings()``).
    out : path, optional
        Write model.toml here (also when the model is refused, for the record).
    report : path, optional
        Write the identification report (figures, identify.md) into this directory.
    columns : mapping of str to str, optional
        Column names of the logs by role, e.g. ``{"roll_deg": "IMU_roll", "motor": "cmd"}`` (``--columns``).
    resample : bool
        Resample irregular timestamps onto a uniform grid instead of refusing them (``--resample``;
        stated in the notes; gaps are never interpolated).
    ulog : UlogOptions, optional
        Signals, torque scale and span of PX4 ``.ulg`` logs (:class:`cwstab.ulog.UlogOptions`).

    Returns
    -------
    IdentifiedModel
        ``.model`` (:class:`RollModel`, SI units), ``.params`` (estimates with standard errors and 95 %
        intervals), ``.fits`` (fit % and residual tests per log), ``.identifiability``, ``.notes``.

    Raises
    ------
    IdentificationError
        Bad logs or outputs, or J, K or B not identified.

    Examples
    --------
    >>> import cwstab
    >>> ident = cwstab.identify(["data/weight_test.csv", "data/motor_steps.csv"])
    >>> m = ident.model
    >>> round(m.J, -1), round(m.K, -2), round(m.B, -1), round(m.Td, 2)   # truth 6374.5, 25489, 3000, 1.0
    (6380.0, 25500.0, 3020.0, 1.0)
    """
    paths = [logs] if isinstance(logs, Path | str) else list(logs)
    return identify_step(
        paths, settings, validate=validate, columns=columns, resample=resample, out=out, report=report, ulog=ulog
    )


def design(
    model: ModelLike = None,
    settings: Settings | Path | str | None = None,
    *,
    delay: float | None = None,
    out: Path | str | None = None,
    double: bool = False,
) -> Design:
    """Design the observer and the MPC gains and review them (``cwstab design``).

    Parameters
    ----------
    model : IdentifiedModel, RollModel, path or None
        The design model: an :func:`identify` result, a :class:`RollModel`, a model.toml, or None for the
        nominal wing. A motor lag Tm is designed as added delay (``Td_eff = Td + Tm``).
    settings : Settings, path or None
        The settings (a TOML path is read as ``--config``); the defaults when None.
    delay : float, optional
        Replace the model's Td, s (needed when Td was not identifiable).
    out : path, optional
        Write the design directory (design.json, design.md, cwstab_gains.h, the C controller) as
        ``cwstab design --out`` does; needs the model as a model.toml path or None (the directory
        records the model's file and hash).
    double : bool
        With ``out``: double-precision C arrays.

    Returns
    -------
    Design
        The design, its review (:class:`DesignReview`) and the settings.

    Raises
    ------
    ConfigError, ModelError, DesignError, ExportError
        Bad settings or model, an unstable nominal loop, or an output directory that cannot be written.

    Examples
    --------
    >>> import cwstab
    >>> d = cwstab.design(cwstab.RollModel(J=6000.0, K=25000.0, B=3000.0, Td=1.0))
    >>> d.review.stable, d.review.grid.n_unstable, d.review.warnings
    (True, 0, ())
    >>> round(d.review.spectral_radius, 2)
    0.77
    """
    s = load_settings(settings) if not isinstance(settings, Settings) else settings
    if out is not None:
        if not (model is None or isinstance(model, Path | str)):
            raise ConfigError(
                "design(out=...): give the model as a model.toml path (identify(..., out=PATH) writes one) "
                "or None for the nominal wing, so that the design directory records where it came from"
            )
        path = None if model is None else Path(model)
        run = design_step(path, None, delay, Path(out), double=double, settings=s)
        _, source, used, _, _ = design_inputs(path, None, delay, s)
        return Design(run.design, run.review, used, source, run.content_hash, run.files)
    if model is None or isinstance(model, Path | str):  # exactly what `cwstab design` makes of the file
        rm, source, used, _, grid = design_inputs(None if model is None else Path(model), None, delay, s)
    else:  # in memory: the plant-scaled defaults and the review grid from the fit's intervals
        rm, source = _design_model(model, delay)
        used = apply_defaults(rm, s)
        se = None
        if isinstance(model, IdentResult):
            se = {p.name: p.stderr for p in model.params if math.isfinite(p.stderr) and not (p.name == "Td" and delay)}
        grid = review_grid(rm, used.mpc.Ts, se)
    bundle = design_estimation_mpc(rm, used)
    review = review_design(bundle, used, grid)
    digest = str(design_to_json(bundle, review, used, source)["content_hash"])
    return Design(bundle, review, used, source, digest)


def _describe(what: str, m: RollModel) -> str:
    return f"{what} J = {m.J:.6g} kg·m², K = {m.K:.6g} N·m/rad, B = {m.B:.6g} N·m·s/rad, Td = {m.delay:.6g} s"


def _design_model(model: ModelLike, delay: float | None) -> tuple[RollModel, str]:
    """The design model and its source description, as :func:`cwstab.steps.inputs.load_model` gives for a path."""
    if model is None or isinstance(model, Path | str):
        return load_model(None if model is None else Path(model), delay)
    what = "identified model" if isinstance(model, IdentResult) else "model"
    rm = model.model if isinstance(model, IdentResult) else model
    if rm.Td is None and delay is None:  # read_design_model's rule for a model.toml without Td
        raise ModelError(f"{what}: it has no Td (the delay was not identifiable); give it with delay=SECONDS")
    rm, notes = design_model(rm, delay)
    return rm, "; ".join((_describe(what, rm), *notes))


def load_design(path: Path | str) -> Design:
    """Read a ``cwstab design`` output (its directory or design.json) back, exactly its gains, and review it.

    Parameters
    ----------
    path : path
        The design directory or its design.json (format and content hash are checked).

    Returns
    -------
    Design
        The stored design and settings; the review is computed again from them.

    Examples
    --------
    >>> import cwstab, tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     written = cwstab.design(out=tmp)
    ...     again = cwstab.load_design(tmp)
    >>> again.content_hash == written.content_hash, again.bundle.fingerprint() == written.bundle.fingerprint()
    (True, True)
    """
    p = Path(path)
    loaded = _load_design_json(p / DESIGN_JSON if p.is_dir() else p)
    review = review_design(loaded.design, loaded.settings)
    source = str(loaded.doc.get("model", {}).get("source", _describe("model", loaded.design.model)))
    return Design(loaded.design, review, loaded.settings, source, loaded.content_hash)


def _plant_model(plant_model: ModelLike) -> RollModel | None:
    if plant_model is None:
        return None
    if isinstance(plant_model, IdentResult):
        return plant_model.model
    if isinstance(plant_model, RollModel):
        return plant_model
    return read_model_toml(plant_model)


def simulate(
    design: Design,
    scenario: str = "step_15lb",
    controller: str = role_name("proposed"),
    *,
    plant_model: ModelLike = None,
) -> SimResult:
    """One closed-loop run: ``controller`` with the design's gains against the plant under ``scenario``.

    The plant is ``design.settings.sim.plant`` (``"simple"`` or ``"motors"``) with the IMU noise of
    ``design.settings.noise``, from rest. For the metrics (settling time, peak, IAE, ...) use
    :func:`compare`, which runs the same simulation.

    Parameters
    ----------
    design : Design
        From :func:`design` or :func:`load_design`.
    scenario : str
        A built-in scenario (``step_15lb``, ``square_gust_15lb``, ``wind_profile``, ``cosine_gust``,
        ``step_25lb``, ``step_30lb``, ``step_15lb_faults``) or one of ``design.settings.scenarios``.
    controller : str
        ``pid``, ``pid_ff``, ``mpc_unconstrained`` or ``mpc_constrained``.
    plant_model : IdentifiedModel, RollModel, path or None
        The simulated plant's parameters when they differ from the design model (model mismatch).

    Returns
    -------
    SimResult
        Time series at the controller rate: ``t`` (s), ``theta`` (rad), ``tip`` (m), ``tau_cmd``,
        ``tau_applied``, ``tau_w``, ``tau_w_hat`` (N·m), and the sensor-gate counters.

    Examples
    --------
    >>> import cwstab
    >>> run = cwstab.simulate(cwstab.design(), "step_15lb", "mpc_unconstrained")
    >>> float(run.t[-1]), round(float(abs(run.tip).max()), 3)   # s; largest wingtip excursion, m
    (60.0, 0.132)
    """
    result = run_compare(
        design.model,
        design.settings,
        [scenario],
        [controller],
        plant_model=_plant_model(plant_model),
        workers=1,
        design=design.bundle,
        design_hash=design.content_hash,
    )
    return result.runs[(result.scenarios[0].name, controller)]


def compare(
    design: Design,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    *,
    plant_model: ModelLike = None,
    limit: bool = False,
    workers: int | None = None,
    out: Path | str | None = None,
) -> CompareResult:
    """Run each controller on each scenario with the design's gains and compute the metrics (``cwstab compare``).

    Parameters
    ----------
    design : Design
        From :func:`design` or :func:`load_design`.
    scenarios, controllers : sequence of str, optional
        Subsets; every scenario and every registered controller by default.
    plant_model : IdentifiedModel, RollModel, path or None
        The simulated plant's parameters when they differ from the design model.
    limit : bool
        Also compute the physical limit of each scenario (about 1 s each) and the ratios to it.
    workers : int, optional
        Processes for the independent runs (default: the CPUs, at most 4; 1 runs in this process).
    out : path, optional
        Write metrics.csv, trajectories.csv, the figures and compare.md into this directory.

    Returns
    -------
    CompareResult
        ``.metrics[(scenario, controller)]`` (:class:`cwstab.metrics.Metrics`), ``.runs`` (SimResults),
        ``.rows()``; :func:`metrics_table` makes a DataFrame of it, :func:`compare_figure` a figure.

    Examples
    --------
    >>> import cwstab
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], ["pid", "mpc_unconstrained"], workers=1)
    >>> for scenario, ctrl, m in result.rows():
    ...     print(scenario, ctrl, f"{m.settling_time_s:.1f} s")
    step_15lb pid 47.9 s
    step_15lb mpc_unconstrained 3.6 s
    """
    result = run_compare(
        design.model,
        design.settings,
        scenarios,
        controllers,
        plant_model=_plant_model(plant_model),
        workers=workers,
        design=design.bundle,
        design_hash=design.content_hash,
        limit=limit,
    )
    if out is not None:
        write_compare_outputs(result, out)
    return result


def compare_figure(result: CompareResult, scenario: str | None = None) -> Figure:
    """The comparison figure of one scenario: wingtip displacement, motor torque, wind torque and its estimates.

    Parameters
    ----------
    result : CompareResult
        From :func:`compare`.
    scenario : str, optional
        Which scenario (the first of the comparison by default).

    Returns
    -------
    matplotlib.figure.Figure
        The figure ``cwstab compare --out`` saves as ``compare_<scenario>.png`` (Agg canvas; no pyplot).

    Examples
    --------
    >>> import cwstab
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], ["pid", "mpc_unconstrained"], workers=1)
    >>> fig = cwstab.compare_figure(result)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['wingtip displacement (cm)', 'motor torque applied (N·m)', 'wind torque (N·m)']
    """
    sc = next((s for s in result.scenarios if scenario in (None, s.name)), None)
    if sc is None:
        known = ", ".join(s.name for s in result.scenarios)
        raise ConfigError(f"scenario {scenario!r}: not in this comparison (expected one of {known})")
    runs = {c: result.runs[(sc.name, c)] for c in result.controllers}
    return _compare_figure(runs, title=f"{sc.name}: {sc.description}")


def metrics_table(result: CompareResult) -> Any:
    """The metrics of a comparison as a :class:`pandas.DataFrame`, one row per (scenario, controller).

    The columns are those of ``metrics.csv`` (units in the names: ``settling_time_s``, ``peak_tip_m``, ...).

    Examples
    --------
    >>> import cwstab
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], ["mpc_unconstrained"], workers=1)
    >>> table = cwstab.metrics_table(result)
    >>> list(table.index.names), round(float(table["settling_time_s"].iloc[0]), 1)
    (['scenario', 'controller'], 3.6)
    """
    import pandas as pd

    rows = [{"scenario": s, "controller": c, **m.row()} for s, c, m in result.rows()]
    frame = pd.DataFrame(rows, columns=["scenario", "controller", *METRIC_COLUMNS])
    return frame.set_index(["scenario", "controller"])
