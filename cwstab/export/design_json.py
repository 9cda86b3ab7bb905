"""``design.json``: every matrix and gain of a design with its units, its sources and a content hash.

Each matrix is stored as ``{"unit": ..., "shape": [...], "value": nested lists}``; floats are written
with Python's shortest round-trip repr, so reading the file gives back the identical float64 values.
``content_hash`` is the SHA-256 of the canonical JSON (sorted keys, no whitespace) of everything
else in the document.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.review import DesignReview
from cwstab.errors import ExportError
from cwstab.fileio import atomic_write_text

FORMAT = "cwstab-design"
"""Value of the document's ``format`` key."""
VERSION = 1
"""Version of the design.json layout."""


def _mat(value: Any, unit: str) -> dict[str, Any]:
    a = np.asarray(value, dtype=float)
    return {"unit": unit, "shape": list(a.shape), "value": a.tolist()}


def _num(value: float, unit: str) -> dict[str, Any]:
    return {"unit": unit, "value": float(value)}


def canonical_json(doc: dict[str, Any]) -> str:
    """Canonical JSON text: sorted keys, no whitespace, ASCII, no NaN/inf."""
    try:
        return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    except ValueError as exc:
        raise ExportError(f"design.json: cannot serialise a non-finite value ({exc})") from None


def content_hash(doc: dict[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of ``doc`` without its ``content_hash`` key."""
    body = {k: v for k, v in doc.items() if k != "content_hash"}
    return hashlib.sha256(canonical_json(body).encode("ascii")).hexdigest()


def design_to_json(
    design: EstimationMPCDesign, review: DesignReview, settings: Settings, model_source: str
) -> dict[str, Any]:
    """The design.json document (a plain dict, ``content_hash`` included).

    Parameters
    ----------
    design : EstimationMPCDesign
        The design.
    review : DesignReview
        Its review (stored under ``review``).
    settings : Settings
        The settings it was designed with (stored in full).
    model_source : str
        Where the model came from (a model.toml path, ``"nominal"``, plus any ``--delay`` override).
    """
    dm, aug, obs, mpc, qp, m = design.dm, design.aug, design.observer, design.mpc, design.qp, design.model
    x_unit = "rows (rad, rad/s)"
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "model": {
            "source": model_source,
            "J": _num(m.J, "kg*m^2"),
            "K": _num(m.K, "N*m/rad"),
            "B": _num(m.B, "N*m*s/rad"),
            "Td": _num(m.delay, "s"),
        },
        "settings": settings.to_dict(),
        "settings_digest": design.settings_digest,
        "discrete": {
            "Ts": _num(dm.Ts, "s"),
            "kd": dm.kd,
            "frac": _num(dm.frac, "s"),
            "n_buffer": dm.n_buffer,
            "A": _mat(dm.A, f"{x_unit} x cols (rad, rad/s)"),
            "B0": _mat(dm.B0, f"{x_unit} per N*m, on tau_m(k-kd)"),
            "B1": _mat(dm.B1, f"{x_unit} per N*m, on tau_m(k-kd-1)"),
            "Bw": _mat(dm.Bw, f"{x_unit} per N*m of wind torque"),
            "C": _mat(dm.C, "rad per state"),
        },
        "augmented": {
            "A_a": _mat(aug.A, "state (rad, rad/s, N*m)"),
            "B0_a": _mat(aug.B0, "(rad, rad/s, -) per N*m, on tau_m(k-kd)"),
            "B1_a": _mat(aug.B1, "(rad, rad/s, -) per N*m, on tau_m(k-kd-1)"),
            "C_a": _mat(aug.C, "rad per state"),
        },
        "observer": {
            "method": obs.method,
            "L": _mat(obs.L, "(1, 1/s, N*m/rad)"),
            "error_eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(obs.error_eigenvalues)],
            "P": None if obs.P is None else _mat(obs.P, "covariance of (rad, rad/s, N*m)"),
        },
        "mpc": {
            "Np": mpc.Np,
            "Phi": _mat(mpc.Phi, "rad per z = (rad, rad/s, N*m x n_buffer)"),
            "Phi_x": _mat(mpc.Phi[:, :2], "rad per (rad, rad/s)"),
            "Phi_b": _mat(mpc.Phi[:, 2:], "rad/(N*m) per buffered command tau_m(k-1..k-n_buffer)"),
            "gamma": _mat(mpc.gamma, "rad/(N*m)"),
            "G": _mat(mpc.G, "rad/(N*m)"),
            "Qc": _mat(mpc.Qc, "1/rad^2 (diagonal)"),
            "Rc": _mat(mpc.Rc, "1/(N*m)^2 (diagonal)"),
            "H": _mat(mpc.H, "1/(N*m)^2"),
            "K_full": _mat(mpc.K_full, "N*m/rad"),
            "k_first": _mat(mpc.k_first, "N*m/rad"),
            "gain_z": _mat(mpc.gain_z, "N*m per z unit"),
            "gain_w": _num(mpc.gain_w, "-"),
        },
        "qp": {
            "Hn": _mat(qp.Hn, "-"),
            "f_map": _mat(qp.f_map, "1/rad"),
            "Gn": _mat(qp.Gn, "-"),
            "tau_max": _num(qp.tau_max, "N*m (v = U/tau_max)"),
            "theta_max": _num(qp.theta_max, "rad"),
            "rho": _num(qp.rho, "- (per unit of theta_max)"),
            "cost_scale": _num(qp.cost_scale, "-"),
        },
        "controller": {
            "tau_max": _num(design.tau_max, "N*m"),
            "wind_alpha": _num(design.wind_alpha, "-"),
        },
        "review": review.to_dict(),
    }
    doc["content_hash"] = content_hash(doc)
    return doc


def dumps_design(doc: dict[str, Any]) -> str:
    """Readable JSON text of a design document: one matrix row per line, keys sorted."""
    canonical_json(doc)  # rejects non-finite values with a clear error
    return _dump(doc, 0) + "\n"


def _dump(obj: Any, level: int) -> str:
    pad, inner = "  " * level, "  " * (level + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{inner}{json.dumps(k)}: {_dump(obj[k], level + 1)}" for k in sorted(obj)]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, list | dict) for v in obj):
        return "[\n" + ",\n".join(inner + _dump(v, level + 1) for v in obj) + "\n" + pad + "]"
    return json.dumps(obj, ensure_ascii=True, allow_nan=False, separators=(", ", ": "))


def write_design_json(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` to ``path`` atomically."""
    atomic_write_text(Path(path), dumps_design(doc))


def read_design_json(path: Path) -> dict[str, Any]:
    """Read a design.json and check its format and content hash."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: cannot read design.json ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ExportError(f"{path}: not a cwstab design.json (format {FORMAT!r} expected)")
    if doc.get("content_hash") != content_hash(doc):
        raise ExportError(f"{path}: content_hash does not match the contents (file edited or damaged)")
    return doc
