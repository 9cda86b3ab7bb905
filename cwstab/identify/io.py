"""The ``model.toml`` writer (the reader is :func:`cwstab.model.read_model_toml`).

Layout: ``[model]`` J, K, B, Td in SI units (Td absent when not identifiable); ``[stderr]`` the
same keys; ``[ci95]`` ``[low, high]`` pairs; ``[bootstrap]`` when run; ``[extra]`` further
estimates (Coulomb friction, torque offset); ``[fit]`` with one ``[fit.logs."NAME"]`` table per
log (fit %, residual tests); ``[[source.logs]]`` path, SHA-256 and role of every log;
``[identifiability]`` one statement per parameter. No timestamps: the same fit writes the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

from cwstab.fileio import atomic_write_text
from cwstab.identify.result import IdentResult
from cwstab.identify.uncertainty import CorrTest


def _v(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return repr(float(x))
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_v(i) for i in x) + "]"
    raise TypeError(f"cannot write {x!r} to TOML")  # pragma: no cover


def _key(k: str) -> str:
    return k if k.replace("_", "").isalnum() and k.isascii() else json.dumps(k, ensure_ascii=False)


def _test_lines(prefix: str, t: CorrTest | None) -> list[str]:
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


def model_toml_text(res: IdentResult) -> str:
    """The text of ``model.toml`` for an identification result."""
    m = res.model
    out = [f"# cwstab identify, method {res.method}; units SI (J kg·m², K N·m/rad, B N·m·s/rad, Td s)", ""]
    out += ["[model]", f"J = {_v(m.J)}", f"K = {_v(m.K)}", f"B = {_v(m.B)}"]
    if m.Td is not None:
        out.append(f"Td = {_v(float(m.Td))}")
    estimated = [p for p in res.params if not (p.name == "Td" and m.Td is None)]
    out += ["", "[stderr]", *(f"{p.name} = {_v(p.stderr)}" for p in estimated)]
    out += ["", "[ci95]", *(f"{p.name} = {_v([p.low, p.high])}" for p in estimated)]
    boot = [p for p in estimated if p.boot_stderr is not None]
    if boot:
        out += ["", "[bootstrap]", f"replicates = {res.settings.bootstrap}", f"seed = {res.settings.seed}"]
        out += ["", "[bootstrap.stderr]", *(f"{p.name} = {_v(p.boot_stderr)}" for p in boot)]
        out += ["", "[bootstrap.ci95]", *(f"{p.name} = {_v([p.boot_low, p.boot_high])}" for p in boot)]
    if res.extra:
        out += ["", "[extra]", *(f"{p.name} = {_v(p.value)}" for p in res.extra)]
        out += [*(f"{p.name}_stderr = {_v(p.stderr)}" for p in res.extra)]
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
    out += ["", "[identifiability]", *(f"{_key(k)} = {_v(v)}" for k, v in res.identifiability.items())]
    if res.notes:
        out.append(f"notes = {_v(list(res.notes))}")
    return "\n".join(out) + "\n"


def write_model_toml(res: IdentResult, path: Path | str) -> None:
    """Write ``model.toml`` atomically (nothing half-written on error)."""
    atomic_write_text(Path(path), model_toml_text(res))
