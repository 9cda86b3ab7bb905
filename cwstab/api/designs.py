"""The front door's :class:`Design` (a design with its review, settings and python-control views) and the
``design`` / ``load_design`` verbs; :mod:`cwstab.api` re-exports them (``cwstab.design(model)``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control

from cwstab.artifacts.design_json import design_to_json
from cwstab.artifacts.design_json import load_design as _load_design_json
from cwstab.artifacts.model_toml import design_model
from cwstab.config import Settings, load_settings
from cwstab.design import statespace
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.defaults import apply_defaults, review_grid
from cwstab.design.review import DesignReview, review_design
from cwstab.errors import ConfigError, ModelError
from cwstab.identify.result import IdentResult
from cwstab.model import RollModel
from cwstab.steps.design import DESIGN_JSON, design_inputs, design_step
from cwstab.steps.inputs import load_model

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
