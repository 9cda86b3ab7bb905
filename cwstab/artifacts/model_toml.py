"""``model.toml``: its layout and the one reader (design, report, sweep, tune); the writer: ``model_toml_write``.

Every module that needs a model file reads it here (:func:`read_model_file`; :func:`read_design_model` for the
model a controller is designed on, with the Td_eff = Td + Tm rule); a bad file is a :class:`ModelError`
naming the file and the field, never swallowed.

Layout: ``[model]`` J, K, B, Td (and Tm when a motor lag was fitted) in SI units (Td absent when not
identifiable); ``[stderr]`` the same keys; ``[ci95]`` ``[low, high]`` pairs; ``[covariance]`` the joint
covariance of the identified parameters (``names`` in the order J, K, B, Td, Tm; ``matrix`` symmetric
positive semi-definite, SI units: kg·m², N·m/rad, N·m·s/rad, s, s); ``[bootstrap]`` when run;
``[extra]`` further estimates (Coulomb friction, torque offset); ``[fit]`` with one
``[fit.logs."NAME"]`` table per log (fit %, residual tests); ``[[source.logs]]`` path, SHA-256 and
role of every log (and, for flight logs, what the import found); ``[noise]`` the sensor noise identified from
the logs (:class:`NoiseEntry`; absent in files written before it, which still load); ``[identifiability]`` one
statement per parameter, the initial-condition decision and its evidence. No timestamps: the same
fit writes the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.artifacts.model_toml_noise import NoiseEntry as NoiseEntry  # the [noise] section, re-exported
from cwstab.artifacts.model_toml_noise import NoiseValue as NoiseValue
from cwstab.artifacts.model_toml_noise import read_noise, toml_number, toml_table
from cwstab.artifacts.model_toml_write import COV_ORDER as COV_ORDER  # the writer, re-exported: one import path
from cwstab.artifacts.model_toml_write import IdentResultLike as IdentResultLike
from cwstab.artifacts.model_toml_write import model_toml_text as model_toml_text
from cwstab.artifacts.model_toml_write import write_model_toml as write_model_toml
from cwstab.errors import ModelError
from cwstab.fileio import read_toml
from cwstab.model import B_MAX, J_RANGE, K_MAX, TD_MAX, RollModel, model_from_mapping
from cwstab.validate import FloatArray, check_scalar

UNITS = {"J": "kg·m²", "K": "N·m/rad", "B": "N·m·s/rad", "Td": "s", "Tm": "s"}
"""SI unit of each model parameter."""


@dataclass(frozen=True)
class ParamEntry:
    """An identified parameter of ``[model]`` with its ``[stderr]`` and ``[ci95]`` (SI, see :data:`UNITS`)."""

    name: str
    value: float
    stderr: float | None
    """NaN or inf when identify could not estimate it; None when the file has none."""
    low: float | None
    high: float | None
    unit: str


@dataclass(frozen=True)
class LogFitEntry:
    """One ``[fit.logs."NAME"]`` table: fit quality on one log."""

    name: str
    role: str
    quantity: str
    fit_pct: float
    samples: int | None
    Ts: float | None
    """Sample time, s."""
    whiteness_passed: bool | None
    independence_passed: bool | None
    whiteness_stat: tuple[float, float] | None = None
    """Portmanteau statistic N·Σρ² and its 99 % χ² threshold."""
    independence_stat: tuple[float, float] | None = None
    """The same for the residual–input cross-correlation."""


@dataclass(frozen=True, eq=False)
class Covariance:
    """A joint covariance of some model parameters (SI), and where it came from."""

    names: tuple[str, ...]
    matrix: FloatArray
    origin: str
    """``"covariance"`` (the model.toml table) or ``"stderr"`` (a diagonal of squared standard errors)."""


@dataclass(frozen=True, eq=False)
class ModelFile:
    """A ``model.toml`` read back and validated (:func:`read_model_file`).

    Attributes
    ----------
    path : str
    model : RollModel
        The ``[model]`` table as written (a fitted motor lag Tm kept; :func:`design_model` folds it into Td).
    cov_names : tuple of str
        Parameters of ``cov`` (subset of J, K, B, Td, Tm in that order); empty when the file has none.
    cov : (p, p) array
        Joint covariance in SI units (kg·m², N·m/rad, N·m·s/rad, s, s), symmetric PSD; shape (0, 0) when absent.
    stderr : dict
        The ``[stderr]`` table (SI; NaN or inf where identify could not estimate), model parameters only.
    params : tuple of ParamEntry
        The ``[model]`` parameters with their standard errors and ``[ci95]`` intervals, in order J, K, B, Td, Tm.
    fits : tuple of LogFitEntry
        The ``[fit.logs]`` tables.
    sources : tuple of (str, str, str)
        (path, sha256, role) of each ``[[source.logs]]``.
    identifiability : tuple of (str, str)
        The ``[identifiability]`` statements.
    uncertainty : dict
        The ``[uncertainty]`` table (which covariance the intervals use, and why).
    noise : NoiseEntry or None
        The ``[noise]`` table: the sensor noise identified from the logs.
    doc : dict
        The whole parsed document.
    """

    path: str
    model: RollModel
    cov_names: tuple[str, ...] = ()
    cov: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    stderr: dict[str, float] = field(default_factory=dict)
    params: tuple[ParamEntry, ...] = ()
    fits: tuple[LogFitEntry, ...] = ()
    sources: tuple[tuple[str, str, str], ...] = ()
    identifiability: tuple[tuple[str, str], ...] = ()
    uncertainty: dict[str, Any] = field(default_factory=dict)
    doc: dict[str, Any] = field(default_factory=dict)
    noise: NoiseEntry | None = None
    """The ``[noise]`` table (None in files without one)."""

    def known_stderr(self) -> dict[str, float]:
        """The finite standard errors (SI); a NaN or inf one (not estimated) is left out."""
        return {k: v for k, v in self.stderr.items() if math.isfinite(v)}

    def spread(self, params: Sequence[str] = COV_ORDER) -> Covariance | None:
        """The uncertainty of ``params``: ``[covariance]`` marginalised to them, else the diagonal of ``[stderr]``².

        Parameters the covariance names but ``params`` does not are marginalised out exactly (their rows
        and columns dropped). Without ``[covariance]``, the known (finite) standard errors of ``params`` give
        a diagonal (no correlation known). None when the file has neither table (or the covariance names
        none of ``params``).
        """
        if "covariance" in self.doc:
            keep = [i for i, name in enumerate(self.cov_names) if name in params]
            if not keep:
                return None
            names = tuple(self.cov_names[i] for i in keep)
            return Covariance(names, self.cov[np.ix_(keep, keep)], "covariance")
        if not self.stderr:
            return None
        se = self.known_stderr()
        names = tuple(k for k in params if k in se)
        return Covariance(names, np.diag(np.square([se[k] for k in names])).reshape(len(names), len(names)), "stderr")


SIGMA_MAX = {"J": J_RANGE[1], "K": K_MAX, "B": B_MAX, "Td": TD_MAX, "Tm": TD_MAX}
"""Largest standard deviation accepted per parameter (SI units): the parameter's whole range (cwstab.model);
a wider spread is not an uncertainty but nonsense (a variance of 1e300 overflows the sweep's draws)."""


def check_spread(source: str, names: Sequence[str], cov: FloatArray, table: str = "[covariance].matrix") -> None:
    """Refuse a covariance (or a diagonal of squared standard errors) wider than :data:`SIGMA_MAX`.

    Raises
    ------
    ModelError
        Naming ``source``, ``table`` and the parameter.
    """
    for i, name in enumerate(names):
        sd = math.sqrt(max(float(cov[i, i]), 0.0))
        hi = SIGMA_MAX.get(name)
        if hi is not None and not sd <= hi:
            raise ModelError(
                f"{source}: {table}: the standard deviation of {name} is {sd:.3g}, more than its whole range "
                f"({hi:g} SI); not an uncertainty"
            )


def _read_doc(path: Path) -> dict[str, Any]:
    return read_toml(path, "model file", ModelError)


def _covariance(table: object, source: str) -> tuple[tuple[str, ...], FloatArray]:
    if not isinstance(table, dict):
        raise ModelError(f"{source}: [covariance] must be a table with names and matrix")
    names, matrix = table.get("names"), table.get("matrix")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ModelError(f"{source}: [covariance].names: expected a list of parameter names")
    order = [n for n in COV_ORDER if n in names]
    if len(set(names)) != len(names) or list(names) != order or len(order) != len(names):
        raise ModelError(f"{source}: [covariance].names: expected a subset of {list(COV_ORDER)} in that order")
    p = len(names)
    try:
        cov = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{source}: [covariance].matrix: expected a {p}×{p} table of numbers") from None
    if cov.shape != (p, p) or not np.all(np.isfinite(cov)):
        raise ModelError(f"{source}: [covariance].matrix: expected a finite {p}×{p} matrix, got shape {cov.shape}")
    scale = max(float(np.max(np.abs(cov))), 1e-300) if p else 1.0
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12 * scale):
        raise ModelError(f"{source}: [covariance].matrix: not symmetric")
    if p and float(np.min(np.linalg.eigvalsh(0.5 * (cov + cov.T)))) < -1e-9 * scale:
        raise ModelError(f"{source}: [covariance].matrix: not positive semidefinite")
    check_spread(source, names, cov)
    return tuple(names), 0.5 * (cov + cov.T)


def _check_stderr(table: object, source: str) -> dict[str, float]:
    """``[stderr]``: a table of numbers >= 0 within :data:`SIGMA_MAX` (NaN or inf: not estimated)."""
    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ModelError(f"{source}: [stderr] must be a table of standard errors")
    out: dict[str, float] = {}
    for k, v in table.items():
        if k not in SIGMA_MAX:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ModelError(f"{source}: [stderr].{k}: expected a number, got {v!r}")
        out[k] = float(v)
        if math.isnan(v) or v == math.inf:
            continue  # identify writes nan/inf for a standard error it could not estimate
        if v < 0:
            raise ModelError(f"{source}: [stderr].{k}: expected >= 0, got {v!r}")
        if v > SIGMA_MAX[k]:  # as check_spread words it (v² may overflow)
            raise ModelError(
                f"{source}: [stderr]: the standard deviation of {k} is {v:.3g}, more than its whole range "
                f"({SIGMA_MAX[k]:g} SI); not an uncertainty"
            )
    return out


def _params(table: dict[str, Any], stderr: dict[str, float], doc: dict[str, Any], source: str) -> list[ParamEntry]:
    ci = toml_table(doc, "ci95", source)
    out = []
    for name in COV_ORDER:
        if name not in table:
            continue
        lo_hi = ci.get(name)
        if lo_hi is not None and (not isinstance(lo_hi, list) or len(lo_hi) != 2):
            raise ModelError(f"{source}: ci95.{name}: expected [low, high], got {lo_hi!r}")
        out.append(
            ParamEntry(
                name=name,
                value=toml_number(table[name], f"{source}: model.{name}"),
                stderr=stderr.get(name),
                low=None if lo_hi is None else toml_number(lo_hi[0], f"{source}: ci95.{name}[0]"),
                high=None if lo_hi is None else toml_number(lo_hi[1], f"{source}: ci95.{name}[1]"),
                unit=UNITS[name],
            )
        )
    return out


def _stat(f: dict[str, Any], prefix: str) -> tuple[float, float] | None:
    stat, thr = f.get(f"{prefix}_stat"), f.get(f"{prefix}_threshold99")
    if isinstance(stat, int | float) and isinstance(thr, int | float):
        return (float(stat), float(thr))
    return None


def _fits(doc: dict[str, Any], source: str) -> list[LogFitEntry]:
    logs = toml_table(doc, "fit", source).get("logs", {})
    if not isinstance(logs, dict):
        raise ModelError(f"{source}: [fit.logs] must be a table of logs")
    out = []
    for name, f in logs.items():
        if not isinstance(f, dict) or "fit_pct" not in f:
            raise ModelError(f"{source}: fit.logs.{name}: expected a table with fit_pct")
        out.append(
            LogFitEntry(
                name=str(name),
                role=str(f.get("role", "")),
                quantity=str(f.get("quantity", "roll")),
                fit_pct=toml_number(f["fit_pct"], f"{source}: fit.logs.{name}.fit_pct"),
                samples=f.get("samples"),
                Ts=f.get("Ts"),
                whiteness_passed=f.get("whiteness_passed"),
                independence_passed=f.get("independence_passed"),
                whiteness_stat=_stat(f, "whiteness"),
                independence_stat=_stat(f, "independence"),
            )
        )
    return out


def _sources(doc: dict[str, Any], source: str) -> tuple[tuple[str, str, str], ...]:
    logs = toml_table(doc, "source", source).get("logs", [])
    if not isinstance(logs, list):
        raise ModelError(f"{source}: [[source.logs]] must be an array of tables")
    return tuple(
        (str(s.get("path", "")), str(s.get("sha256", "")), str(s.get("role", ""))) for s in logs if isinstance(s, dict)
    )


def model_file_from_doc(doc: dict[str, Any], source: str) -> ModelFile:
    """Validate a parsed ``model.toml`` (see :func:`read_model_file`); errors name ``source`` and the field."""
    table = doc.get("model")
    if not isinstance(table, dict):
        raise ModelError(f"{source}: has no [model] table with J, K, B, Td")
    ident = toml_table(doc, "identifiability", source)
    for k in ("J", "K", "B"):
        why = ident.get(k)
        if isinstance(why, str) and why.startswith("not identified"):
            raise ModelError(f"{source}: [identifiability].{k}: {why}; the model is not usable")
    model = model_from_mapping(table, source)
    stderr = _check_stderr(doc.get("stderr"), source)
    names: tuple[str, ...] = ()
    cov = np.zeros((0, 0))
    if "covariance" in doc:
        names, cov = _covariance(doc["covariance"], source)
        missing = [n for n in names if n not in table]
        if missing:
            raise ModelError(f"{source}: [covariance] names {missing[0]} but [model] has no {missing[0]}")
    return ModelFile(
        path=source,
        model=model,
        cov_names=names,
        cov=cov,
        stderr=stderr,
        params=tuple(_params(table, stderr, doc, source)),
        fits=tuple(_fits(doc, source)),
        sources=_sources(doc, source),
        identifiability=tuple((str(k), str(v)) for k, v in ident.items() if isinstance(v, str)),
        uncertainty=dict(toml_table(doc, "uncertainty", source)),
        doc=doc,
        noise=read_noise(doc, source),
    )


def read_model_file(path: Path | str) -> ModelFile:
    """Read and validate a whole ``model.toml`` (the model, its covariance and the other tables).

    Raises
    ------
    ModelError
        One line naming the file and the field (unreadable file, bad TOML, a missing or invalid value).
    """
    path = Path(path)
    return model_file_from_doc(_read_doc(path), str(path))


def read_model_toml(path: Path | str) -> RollModel:
    """The ``[model]`` table of a ``model.toml`` written by ``cwstab identify`` (or by hand), as written."""
    return read_model_file(path).model


def read_covariance(path: Path | str) -> tuple[tuple[str, ...], FloatArray]:
    """``(names, matrix)`` of the ``[covariance]`` table (empty names and a 0×0 array when absent)."""
    mf = read_model_file(path)
    return mf.cov_names, mf.cov


def design_model(model: RollModel, delay: float | None = None) -> tuple[RollModel, tuple[str, ...]]:
    """The model a controller is designed on, and what was changed (one note per change).

    ``delay`` (s, ``--delay``) replaces Td. A motor lag Tm is taken as added delay, the documented
    approximation (docs/identify.md): ``Td_eff = Td + Tm`` and Tm = 0.
    """
    notes: list[str] = []
    if delay is not None:
        delay = check_scalar("--delay", delay, low=0.0, high=TD_MAX, error=ModelError)
        model = model.with_delay(delay)
        notes.append(f"Td = {delay:.17g} s from --delay")
    if model.Tm > 0.0:
        eff = model.effective_delay
        notes.append(f"motor lag Tm = {model.Tm:.6g} s taken as delay: Td_eff = Td + Tm = {eff:.6g} s")
        model = RollModel(model.J, model.K, model.B, eff)
    return model, tuple(notes)


def read_design_model(path: Path | str, delay: float | None = None) -> tuple[RollModel, tuple[str, ...]]:
    """:func:`design_model` of a ``model.toml``; a model without Td (not identifiable) needs ``delay``.

    Raises
    ------
    ModelError
        As :func:`read_model_file`, or no Td and no ``delay``.
    """
    if delay is not None:
        delay = check_scalar("--delay", delay, low=0.0, high=TD_MAX, error=ModelError)
    model = read_model_toml(path)
    if model.Td is None and delay is None:
        raise ModelError(f"{path}: the model has no Td (the delay was not identifiable); give it with --delay SECONDS")
    return design_model(model, delay)
