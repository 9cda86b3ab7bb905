"""``model.toml``'s writer: the text ``cwstab identify`` writes (its layout: :mod:`cwstab.artifacts.model_toml`).

The one reader is :mod:`cwstab.artifacts.model_toml`, which re-exports :func:`write_model_toml` and
:func:`model_toml_text`; a file written here and read there round-trips (tests/test_model_toml.py).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from cwstab.fileio import atomic_write_text
from cwstab.model import RollModel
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


ANGLE_METHOD = (
    "white σ from the second differences of each estimation log's output-error residual (Gasser, Sroka & "
    "Jennen-Steinmetz 1986), pooled over the logs; 95 % χ² interval with Satterthwaite's effective degrees of "
    "freedom (docs/identify.md)"
)
RATE_METHOD = (
    "rest segments found in the gyro record; white σ by second differences, bias the rest mean (block-means t "
    "interval), bias instability min σ_A / 0.664 of the overlapping Allan deviation (IEEE Std 952-1997) with a "
    "χ²(N/m − 1) interval (docs/identify.md)"
)


def _ci(e: Any) -> list[float]:
    return [float(e.low), float(e.high)]


def noise_lines(nz: Any) -> list[str]:
    """The ``[noise]`` table of an identification's :class:`cwstab.identify.noise_logs.NoiseResult` (none: [])."""
    if nz is None:
        return []
    a = nz.angle if nz.angle is not None and nz.angle.value > 0 else None  # a σ of 0: no noise seen, none written
    g = nz.gyro if nz.gyro is not None and nz.gyro.sigma.value > 0 else None
    if a is None and g is None:
        return []
    out = ["", "[noise]"]
    if a is not None:
        out += [f"angle_method = {_v(ANGLE_METHOD)}", f"angle_sigma_rad = {_v(a.value)}", f"angle_ci95 = {_v(_ci(a))}"]
        out += [f"angle_dof = {_v(float(a.dof))}", f"angle_samples = {a.n}", f"angle_white = {_v(a.white)}"]
    if nz.angle_rest is not None and nz.angle_rest.value > 0:
        r = nz.angle_rest
        out += [f"angle_rest_sigma_rad = {_v(r.value)}", f"angle_rest_ci95 = {_v(_ci(r))}"]
    if nz.angle_quantum is not None:
        out.append(f"angle_quantum_rad = {_v(float(nz.angle_quantum))}")
    if g is not None:
        out += [f"rate_method = {_v(RATE_METHOD)}", f"rate_signal = {_v(nz.gyro_signal)}", f"rate_Ts = {_v(g.Ts)}"]
        out += [f"rate_sigma_rad_s = {_v(g.sigma.value)}", f"rate_ci95 = {_v(_ci(g.sigma))}"]
        out += [f"rate_white = {_v(g.sigma.white)}", f"rate_rest_s = {_v(g.rest_s)}"]
        if g.sigma_avg is not None:
            out += [f"rate_avg_s = {_v(g.avg_s)}", f"rate_avg_sigma_rad_s = {_v(g.sigma_avg.value)}"]
            out += [f"rate_avg_ci95 = {_v(_ci(g.sigma_avg))}"]
        if g.bias is not None:
            out += [f"bias_rad_s = {_v(g.bias)}", f"bias_ci95 = {_v([g.bias_low, g.bias_high])}"]
            out += [f"bias_instability_rad_s = {_v(g.bias_instability)}"]
            out += [f"bias_instability_ci95 = {_v([g.bias_instability_low, g.bias_instability_high])}"]
            out += [f"bias_instability_tau_s = {_v(g.bias_instability_tau_s)}"]
            out += [f"bias_instability_floor_reached = {_v(g.floor_reached)}"]
    if nz.notes:
        out.append(f"notes = {_v(list(nz.notes))}")
    for name, e, what in nz.angle_logs:
        if not e.value > 0:
            continue
        out += ["", f"[noise.logs.{_key(name)}]", f"angle_sigma_rad = {_v(e.value)}", f"angle_ci95 = {_v(_ci(e))}"]
        out += [f"angle_from = {_v(what)}", f"angle_white = {_v(e.white)}"]
    return out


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
    out += noise_lines(getattr(res, "noise", None))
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
