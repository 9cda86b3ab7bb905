"""The front door for Python and notebooks: logs → model → design → simulation → comparison.

``import cwstab`` makes these available lazily (nothing heavy is imported until a name is used)::

    ident = cwstab.identify(["data/weight_test.csv", "data/motor_steps.csv"])   # IdentifiedModel
    d = cwstab.design(ident)                                                    # Design
    run = cwstab.simulate(d, "step_15lb", cwstab.controller_name("clipped"))    # SimResult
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

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from cwstab.api.designs import CLOSED_LOOP_INPUTS as CLOSED_LOOP_INPUTS
from cwstab.api.designs import CLOSED_LOOP_OUTPUTS as CLOSED_LOOP_OUTPUTS
from cwstab.api.designs import Design, ModelLike, design, load_design
from cwstab.artifacts.model_toml import read_model_toml
from cwstab.compare.outputs import write_compare_outputs
from cwstab.compare.run import CompareResult, run_compare
from cwstab.config import Settings
from cwstab.controllers.registry import role_name
from cwstab.errors import ConfigError
from cwstab.identify.result import IdentResult, IdentSettings
from cwstab.metrics import METRIC_COLUMNS
from cwstab.model import RollModel
from cwstab.plotting import compare_figure as _compare_figure
from cwstab.simulate.closed_loop import SimResult
from cwstab.steps.identify import identify_step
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
    "controller_name",
    "design",
    "identify",
    "load_design",
    "metrics_table",
    "simulate",
]

IdentifiedModel = IdentResult
"""What :func:`identify` returns: :class:`cwstab.identify.result.IdentResult` (``.model``, ``.params``, ``.fits``)."""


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
    >>> run = cwstab.simulate(cwstab.design(), "step_15lb", cwstab.controller_name("clipped"))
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


def controller_name(role: str) -> str:
    """The registered controller playing ``role`` in the paper's comparison (a name ``simulate`` and
    ``compare`` take): ``"baseline"`` the PID, ``"clipped"`` the unconstrained MPC with its command clipped,
    ``"proposed"`` the constrained MPC.

    Examples
    --------
    >>> import cwstab
    >>> cwstab.controller_name("proposed") != cwstab.controller_name("clipped")
    True
    """
    return role_name(role)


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
    >>> pid_and_mpc = [cwstab.controller_name("baseline"), cwstab.controller_name("clipped")]
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], pid_and_mpc, workers=1)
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
    >>> pid_and_mpc = [cwstab.controller_name("baseline"), cwstab.controller_name("clipped")]
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], pid_and_mpc, workers=1)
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
    >>> result = cwstab.compare(cwstab.design(), ["step_15lb"], [cwstab.controller_name("clipped")], workers=1)
    >>> table = cwstab.metrics_table(result)
    >>> list(table.index.names), round(float(table["settling_time_s"].iloc[0]), 1)
    (['scenario', 'controller'], 3.6)
    """
    import pandas as pd

    rows = [{"scenario": s, "controller": c, **m.row()} for s, c, m in result.rows()]
    frame = pd.DataFrame(rows, columns=["scenario", "controller", *METRIC_COLUMNS])
    return frame.set_index(["scenario", "controller"])
