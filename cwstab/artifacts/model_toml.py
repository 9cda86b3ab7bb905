"""``model.toml``: the writer (``cwstab identify``) and the reader (design, report, simulate-log), in one place.

Layout: ``[model]`` J, K, B, Td (and Tm when a motor lag was fitted) in SI units (Td absent when not
identifiable); ``[stderr]`` the same keys; ``[ci95]`` ``[low, high]`` pairs; ``[covariance]`` the joint
covariance of the identified parameters (``names`` in the order J, K, B, Td, Tm; ``matrix`` symmetric
positive semi-definite, SI units: kg·m², N·m/rad, N·m·s/rad, s, s); ``[bootstrap]`` when run;
``[extra]`` further estimates (Coulomb friction, torque offset); ``[fit]`` with one
``[fit.logs."NAME"]`` table per log (fit %, residual tests); ``[[source.logs]]`` path, SHA-256 and
role of every log (and, for flight logs, what the import found); ``[identifiability]`` one
statement per parameter, the initial-condition decision and its evidence. No timestamps: the same
fit writes the same bytes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from cwstab.errors import ModelError
from cwstab.fileio import atomic_write_text, read_toml
from cwstab.model import B_MAX, J_RANGE, K_MAX, TD_MAX, RollModel, model_from_mapping
from cwstab.validate import FloatArray


class IdentResultLike(Protocol):
    """What the writer reads of :class:`cwstab.identify.IdentResult` (structural: artifacts sit below identify)."""

    @property
    def model(self) -> RollModel: ...
    @property
    def method(self) -> str: ...
    @property
    def params(self) -> Sequence[Any]: ...
    @property
    def fits(self) -> Sequence[Any]: ...
    @property
    def extra(self) -> Sequence[Any]: ...
    @property
    def identifiability(self) -> Mapping[str, str]: ...
    @property
    def notes(self) -> Sequence[str]: ...
    @property
    def residual_sigma(self) -> float: ...
    @property
    def settings(self) -> Any: ...
    @property
    def covariance(self) -> tuple[tuple[str, ...], FloatArray] | None: ...
    @property
    def sources(self) -> Mapping[str, Mapping[str, object]]: ...


COV_ORDER = ("J", "K", "B", "Td", "Tm")
"""Order of the parameters in ``[covariance]`` (only the identified ones appear)."""


def _v(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        return repr(float(x))
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_v(i) for i in x) + "]"
    raise TypeError(f"cannot write {x!r} to TOML")  # pragma: no cover


def _key(k: str) -> str:
    return k if k.replace("_", "").isalnum() and k.isascii() else json.dumps(k, ensure_ascii=False)


def _test_lines(prefix: str, t: Any) -> list[str]:
    if t is None:
        return [f"{prefix}_passed = true", f'{prefix}_note = "no varying input: test not applicable"']
    return [
        f"{prefix}_passed = {_v(t.passed)}",
        f"{prefix}_stat = {_v(t.stat)}",
        f"{prefix}_threshold99 = {_v(t.threshold)}",
        f"{prefix}_max_abs = {_v(t.max_abs)}",
        f"{prefix}_bound99 = {_v(t.bound99)}",
        f"{prefix}_lags_outside = {t.outside}",
        f"{prefix}_lags = {t.lags}",
    ]


def _table_lines(name: str, items: dict[str, Any]) -> list[str]:
    return ["", f"[{name}]", *(f"{_key(k)} = {_v(v)}" for k, v in items.items())]


def model_toml_text(res: IdentResultLike) -> str:
    """The text of ``model.toml`` for an identification result."""
    m = res.model
    units = "units SI (J kg·m², K N·m/rad, B N·m·s/rad, Td s, Tm s)"
    if any(str(s.get("torque_unit", "")).startswith("normalised") for s in res.sources.values()):
        # a ULog read without --torque-scale (cwstab.ulog.NORMALISED): [source.logs] torque_unit says so
        units = "units per u = one unit of the normalised command, not SI (J u·s²/rad, K u/rad, B u·s/rad, Td s, Tm s)"
    out = [f"# cwstab identify, method {res.method}; {units}", ""]
    out += ["[model]", f"J = {_v(m.J)}", f"K = {_v(m.K)}", f"B = {_v(m.B)}"]
    if m.Td is not None:
        out.append(f"Td = {_v(float(m.Td))}")
    if m.Tm > 0.0:
        out.append(f"Tm = {_v(float(m.Tm))}")
    shown = {"J", "K", "B", *(["Td"] if m.Td is not None else []), *(["Tm"] if m.Tm > 0.0 else [])}
    estimated = [p for p in res.params if p.name in shown]
    out += ["", "[stderr]", *(f"{p.name} = {_v(p.stderr)}" for p in estimated)]
    out += ["", "[ci95]", *(f"{p.name} = {_v([p.low, p.high])}" for p in estimated)]
    if res.covariance is not None:
        names, cov = res.covariance
        out += ["", "[covariance]", f"names = {_v(list(names))}", "matrix = ["]
        out += [f"    {_v([float(c) for c in row])}," for row in np.asarray(cov)]
        out += ["]"]
    boot = [p for p in estimated if p.boot_stderr is not None]
    if boot:
        out += ["", "[bootstrap]", f"replicates = {res.settings.bootstrap}", f"seed = {res.settings.seed}"]
        out += ["", "[bootstrap.stderr]", *(f"{p.name} = {_v(p.boot_stderr)}" for p in boot)]
        out += ["", "[bootstrap.ci95]", *(f"{p.name} = {_v([p.boot_low, p.boot_high])}" for p in boot)]
    if res.extra:
        out += ["", "[extra]", *(f"{p.name} = {_v(p.value)}" for p in res.extra)]
        out += [*(f"{p.name}_stderr = {_v(p.stderr)}" for p in res.extra)]
    unc = getattr(res, "uncertainty", None)  # which covariance the intervals use, and why (identify)
    if unc:
        out += _table_lines("uncertainty", dict(unc))
    out += ["", "[fit]", f"method = {_v(res.method)}", f"residual_sigma = {_v(res.residual_sigma)}"]
    for f in res.fits:
        out += [
            "",
            f"[fit.logs.{_key(f.name)}]",
            f"role = {_v(f.role)}",
            f"quantity = {_v(f.quantity)}",
            f"fit_pct = {_v(f.fit_pct)}",
            f"rms_residual = {_v(f.rms_resid)}",
            f"samples = {f.n}",
            f"Ts = {_v(f.Ts)}",
        ]
        out += _test_lines("whiteness", f.whiteness) + _test_lines("independence", f.independence)
    for f in res.fits:
        out += ["", "[[source.logs]]", f"path = {_v(f.path)}", f"sha256 = {_v(f.sha256)}", f"role = {_v(f.role)}"]
        src = res.sources.get(f.path, {})
        out += [f"{_key(k)} = {_v(v)}" for k, v in src.items() if not isinstance(v, dict)]
        for k, v in src.items():
            if isinstance(v, dict):
                out += ["", f"[source.logs.{_key(k)}]", *(f"{_key(str(a))} = {_v(b)}" for a, b in v.items())]
    out += ["", "[identifiability]", *(f"{_key(k)} = {_v(v)}" for k, v in res.identifiability.items())]
    if res.notes:
        out.append(f"notes = {_v(list(res.notes))}")
    return "\n".join(out) + "\n"


def write_model_toml(res: IdentResultLike, path: Path | str) -> None:
    """Write ``model.toml`` atomically (nothing half-written on error)."""
    atomic_write_text(Path(path), model_toml_text(res))


@dataclass(frozen=True, eq=False)
class ModelFile:
    """A ``model.toml`` read back.

    Attributes
    ----------
    path : str
    model : RollModel
        The ``[model]`` table.
    cov_names : tuple of str
        Parameters of ``cov`` (subset of J, K, B, Td, Tm in that order); empty when the file has none.
    cov : (p, p) array
        Joint covariance in SI units (kg·m², N·m/rad, N·m·s/rad, s, s), symmetric PSD; shape (0, 0) when absent.
    doc : dict
        The whole parsed document (stderr, ci95, fit, source, identifiability tables).
    """

    path: str
    model: RollModel
    cov_names: tuple[str, ...] = ()
    cov: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    doc: dict[str, Any] = field(default_factory=dict)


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


def _check_stderr(table: object, source: str) -> None:
    """``[stderr]``: a table of numbers >= 0 within :data:`SIGMA_MAX` (NaN or inf: not estimated)."""
    if table is None:
        return
    if not isinstance(table, dict):
        raise ModelError(f"{source}: [stderr] must be a table of standard errors")
    for k, v in table.items():
        if k not in SIGMA_MAX:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ModelError(f"{source}: [stderr].{k}: expected a number, got {v!r}")
        if math.isnan(v) or v == math.inf:
            continue  # identify writes nan/inf for a standard error it could not estimate
        if v < 0:
            raise ModelError(f"{source}: [stderr].{k}: expected >= 0, got {v!r}")
        if v > SIGMA_MAX[k]:  # as check_spread words it (v² may overflow)
            raise ModelError(
                f"{source}: [stderr]: the standard deviation of {k} is {v:.3g}, more than its whole range "
                f"({SIGMA_MAX[k]:g} SI); not an uncertainty"
            )


def read_model_file(path: Path | str) -> ModelFile:
    """Read and validate a whole ``model.toml`` (the model, its covariance and the other tables)."""
    path = Path(path)
    doc = _read_doc(path)
    table = doc.get("model")
    if not isinstance(table, dict):
        raise ModelError(f"{path}: has no [model] table with J, K, B, Td")
    ident = doc.get("identifiability", {})
    if isinstance(ident, dict):
        for k in ("J", "K", "B"):
            why = ident.get(k)
            if isinstance(why, str) and why.startswith("not identified"):
                raise ModelError(f"{path}: [identifiability].{k}: {why}; the model is not usable")
    model = model_from_mapping(table, str(path))
    _check_stderr(doc.get("stderr"), str(path))
    if "covariance" in doc:
        names, cov = _covariance(doc["covariance"], str(path))
        missing = [n for n in names if n not in table]
        if missing:
            raise ModelError(f"{path}: [covariance] names {missing[0]} but [model] has no {missing[0]}")
        return ModelFile(str(path), model, names, cov, doc)
    return ModelFile(str(path), model, doc=doc)


def read_model_toml(path: Path | str) -> RollModel:
    """The ``[model]`` table of a ``model.toml`` written by ``cwstab identify`` (or by hand)."""
    return read_model_file(path).model


def read_covariance(path: Path | str) -> tuple[tuple[str, ...], FloatArray]:
    """``(names, matrix)`` of the ``[covariance]`` table (empty names and a 0×0 array when absent)."""
    mf = read_model_file(path)
    return mf.cov_names, mf.cov
