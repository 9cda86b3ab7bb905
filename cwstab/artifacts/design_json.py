"""``design.json``: every matrix and gain of a design with its units, its sources and a content hash.

Each matrix is stored as ``{"unit": ..., "shape": [...], "value": nested lists}``; floats are written
with Python's shortest round-trip repr, so reading the file gives back the identical float64 values.
``content_hash`` is the SHA-256 of the canonical JSON (sorted keys, no whitespace) of everything
else in the document. :func:`load_design` reads a file back into the :class:`EstimationMPCDesign`
and the :class:`Settings` it was made with — bit for bit the arrays that were written, so
``cwstab compare --design DIR`` simulates exactly the exported gains.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cwstab.artifacts.design_check import check_loaded_design
from cwstab.config import Settings, settings_from_mapping
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.mpc import MPCDesign, blocking_matrix
from cwstab.design.qp import QPData
from cwstab.design.review import DesignReview
from cwstab.errors import CwstabError, ExportError
from cwstab.estimators.gains import ObserverDesign
from cwstab.estimators.imu.design import design_imu_estimator
from cwstab.estimators.registry import STRUCTURE_NAMES, STRUCTURES, structure, structure_of
from cwstab.fileio import atomic_write_text, read_json
from cwstab.model import AugmentedModel, DiscreteRollModel, RollModel
from cwstab.ranges import MAX_DELAY_SAMPLES
from cwstab.registry import structure_params
from cwstab.safety import GateParams
from cwstab.validate import check_int, check_scalar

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
    kind = structure_of(aug)
    # the units of the wind states after the torque (the ramp's rate), their input taps and their gains
    r_x = "".join(f", {st.unit}" for st in kind.states)
    r_u = ", -" * len(kind.states)
    r_l = "".join(f", {st.gain_unit}" for st in kind.states)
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
            "A_a": _mat(aug.A, f"state (rad, rad/s, N*m{r_x})"),
            "B0_a": _mat(aug.B0, f"(rad, rad/s, -{r_u}) per N*m, on tau_m(k-kd)"),
            "B1_a": _mat(aug.B1, f"(rad, rad/s, -{r_u}) per N*m, on tau_m(k-kd-1)"),
            "C_a": _mat(aug.C, "rad per state"),
        },
        "observer": {
            "method": obs.method,
            "disturbance": kind.name,
            "L": _mat(obs.L, f"(1, 1/s, N*m/rad{r_l})"),
            "error_eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(obs.error_eigenvalues)],
            "P": None if obs.P is None else _mat(obs.P, f"covariance of (rad, rad/s, N*m{r_x})"),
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
        "gate": _gate(design.gate),
        "review": review.to_dict(),
    }
    declared = {q.name: q for q in structure_params()}
    for name in kind.params:  # the structure's own settings, its derived numbers and its prediction columns
        doc["observer"][name] = _num(settings.observer.param(name), declared[name].unit)
    for d in kind.derived:
        doc["observer"][d.key] = _num(float(aug.A[2 + d.row, 2 + d.col]), d.unit)
    for j, st in enumerate(kind.states):
        assert mpc.gamma_wind is not None
        gw = np.ascontiguousarray(mpc.gamma_wind[:, j])
        doc["mpc"][f"gamma_{st.name}"] = _mat(gw, f"rad/({st.unit}): output response to {st.text}")
    doc["content_hash"] = content_hash(doc)
    return doc


GATE_UNITS = {
    "theta_bound": "rad",
    "gate": "rad (0 = no innovation gate)",
    "reacquire": "samples",
    "stale": "samples (0 = off)",
    "fail_samples": "samples",
    "ramp_step": "N*m per sample",
    "tau_max": "N*m",
}
"""Units of the sensor gate's numbers (:class:`cwstab.safety.GateParams`), stored under ``gate``."""


def _gate(g: GateParams) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(GateParams):
        v = getattr(g, f.name)
        out[f.name] = {"unit": GATE_UNITS[f.name], "value": v if isinstance(v, int) else float(v)}
    return out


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
    doc = read_json(path, "design.json", ExportError)  # size and nesting depth bounded
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ExportError(f"{path}: not a cwstab design.json (format {FORMAT!r} expected)")
    try:
        digest = content_hash(doc)
    except ExportError as exc:  # a NaN or an infinity: not a file cwstab wrote
        raise ExportError(f"{path}: {exc}") from None
    if doc.get("content_hash") != digest:
        raise ExportError(f"{path}: content_hash does not match the contents (file edited or damaged)")
    return doc


@dataclass(frozen=True, eq=False)
class LoadedDesign:
    """A design.json read back.

    Attributes
    ----------
    design : EstimationMPCDesign
        Every matrix exactly as written (float64 round trip).
    settings : Settings
        The settings it was designed with (its digest is the design's ``settings_digest``).
    content_hash : str
        The document's content hash.
    doc : dict
        The whole document.
    """

    design: EstimationMPCDesign
    settings: Settings
    content_hash: str
    doc: dict[str, Any]


def _gate_from(g: Any) -> GateParams:
    def v(k: str) -> float:
        return _val(g[k], f"gate.{k}")

    def n(k: str) -> int:
        return check_int(f"gate.{k}", g[k]["value"], low=0, error=ExportError)

    return GateParams(
        theta_bound=v("theta_bound"),
        gate=v("gate"),
        reacquire=n("reacquire"),
        stale=n("stale"),
        fail_samples=n("fail_samples"),
        ramp_step=v("ramp_step"),
        tau_max=v("tau_max"),
    )


def _arr(node: Any, where: str) -> np.ndarray:
    try:
        if not isinstance(node["value"], list) or not isinstance(node["shape"], list):
            raise TypeError
        a = np.asarray(node["value"], dtype=float)
        shape = tuple(node["shape"])
    except (KeyError, TypeError, ValueError):
        raise ExportError(f"{where}: expected {{unit, shape, value}} with numeric nested lists") from None
    if a.shape != shape:
        raise ExportError(f"{where}: value has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ExportError(f"{where}: expected finite values")
    return a


def _val(node: Any, where: str) -> float:
    if not isinstance(node, dict) or "value" not in node:
        raise ExportError(f"{where}: expected {{unit, value}}")
    return check_scalar(where, node["value"], error=ExportError)  # a finite number, not a string or a bool


def _num_of(x: Any) -> float:
    return check_scalar("observer.error_eigenvalues", x, error=ExportError)


def _wind_model(o: Any, p: Any, aug: AugmentedModel, settings: Settings) -> np.ndarray | None:
    """``mpc.gamma_<state>`` of the wind states after the torque as ``Γ_w`` (None: the torque alone), checked
    against the other sections (and the structure's derived numbers against ``A_a``).

    A file without ``observer.disturbance`` (written before the ramp model existed) is a constant design.
    """
    kind = o.get("disturbance", STRUCTURE_NAMES[0])
    if kind != settings.observer.disturbance:
        raise ExportError(
            f"observer.disturbance: {kind!r}, but the stored settings say {settings.observer.disturbance!r}"
        )
    spec = structure(kind)
    n = spec.n_states
    if aug.A.shape != (n, n) or aug.B0.shape != (n,) or aug.B1.shape != (n,) or aug.C.shape != (1, n):
        raise ExportError(f"augmented: expected {n} observer states for the {kind} wind model, got A_a {aug.A.shape}")
    own = {st.name for st in spec.states}
    for other in (st.name for s in STRUCTURES for st in s.states if st.name not in own):
        if f"gamma_{other}" in p:
            raise ExportError(f"mpc.gamma_{other}: present, but the wind model is {kind}")
    if not spec.states:
        return None
    Np = check_int("mpc.Np", p["Np"], low=1, error=ExportError)
    cols = []
    for st in spec.states:
        key = f"gamma_{st.name}"
        if key not in p:
            raise ExportError(f"mpc.{key}: missing (the {kind} wind model needs it)")
        g = _arr(p[key], f"mpc.{key}")
        if g.shape != (Np,):
            raise ExportError(f"mpc.{key}: expected shape ({Np},), got {g.shape}")
        cols.append(g)
    for d in spec.derived:
        v = _val(o[d.key], f"observer.{d.key}")
        i, j = 2 + d.row, 2 + d.col
        if v != float(aug.A[i, j]):
            raise ExportError(f"observer.{d.key}: {v!r}, but augmented.A_a[{i}][{j}] is {float(aug.A[i, j])!r}")
    return np.column_stack(cols)


def design_from_json(doc: dict[str, Any], where: str = "design.json") -> LoadedDesign:
    """Rebuild the design and its settings from a design.json document (see :func:`read_design_json`).

    Raises
    ------
    ExportError
        A section is missing or malformed, or the stored settings do not give the stored digest.
    """
    try:
        settings = settings_from_mapping(doc["settings"])
        m, d, a, o, p, q = (doc[k] for k in ("model", "discrete", "augmented", "observer", "mpc", "qp"))
        model = RollModel(J=_val(m["J"], "model.J"), K=_val(m["K"], "model.K"), B=_val(m["B"], "model.B"),
                          Td=_val(m["Td"], "model.Td"))  # fmt: skip
        kd = check_int("discrete.kd", d["kd"], low=0, high=MAX_DELAY_SAMPLES, error=ExportError)
        Np = check_int("mpc.Np", p["Np"], low=1, high=2000, error=ExportError)  # the range of mpc.Np
        dm = DiscreteRollModel(
            model, _val(d["Ts"], "discrete.Ts"), kd, _val(d["frac"], "discrete.frac"),
            *(_arr(d[k], f"discrete.{k}") for k in ("A", "B0", "B1", "Bw", "C")),
        )  # fmt: skip
        aug = AugmentedModel(*(_arr(a[k], f"augmented.{k}") for k in ("A_a", "B0_a", "B1_a", "C_a")))
        eig = np.array([complex(_num_of(z[0]), _num_of(z[1])) for z in o["error_eigenvalues"]])
        P = None if o.get("P") is None else _arr(o["P"], "observer.P")
        observer = ObserverDesign(L=_arr(o["L"], "observer.L"), method=str(o["method"]), error_eigenvalues=eig, P=P)
        if observer.L.shape != (aug.n,):
            raise ExportError(
                f"observer.L: expected shape ({aug.n},) (one gain per observer state), got {observer.L.shape}"
            )
        keys = ("Phi", "gamma", "G", "Qc", "Rc", "H", "K_full", "k_first")
        Phi, gamma, G, Qc, Rc, H, K_full, k_first = (_arr(p[k], f"mpc.{k}") for k in keys)
        gamma_wind = _wind_model(o, p, aug, settings)
        mpc = MPCDesign(
            Np, Phi, gamma, G, Qc, Rc, H, K_full, k_first,
            T=blocking_matrix(Np, settings.mpc.horizon_blocks),  # move blocking: from the stored settings
            gamma_wind=gamma_wind,
        )  # fmt: skip
        qp = QPData(
            Hn=_arr(q["Hn"], "qp.Hn"),
            f_map=_arr(q["f_map"], "qp.f_map"),
            Gn=_arr(q["Gn"], "qp.Gn"),
            tau_max=_val(q["tau_max"], "qp.tau_max"),
            theta_max=_val(q["theta_max"], "qp.theta_max"),
            rho=_val(q["rho"], "qp.rho"),
            cost_scale=_val(q["cost_scale"], "qp.cost_scale"),
            iter_cap=settings.mpc.qp_iter_cap,  # the cap the C header exports (issue 13)
        )
        gate = _gate_from(doc["gate"])
        c = doc["controller"]
        design = EstimationMPCDesign(
            model=model, dm=dm, aug=aug, observer=observer, mpc=mpc, qp=qp,
            tau_max=_val(c["tau_max"], "controller.tau_max"), wind_alpha=_val(c["wind_alpha"], "controller.wind_alpha"),
            settings_digest=str(doc["settings_digest"]), gate=gate,
            # the IMU estimator is a pure function of the model and the stored settings: designed again here
            sensing=None if settings.observer.sensors == "angle" else design_imu_estimator(model, settings, dm.Ts),
        )  # fmt: skip
        if settings.digest() != design.settings_digest:
            raise ExportError(f"the stored settings give digest {settings.digest()}, not {design.settings_digest}")
        check_loaded_design(design, settings)  # the hash proves nothing about the values
    except ExportError as exc:
        raise ExportError(f"{where}: {exc}") from None
    except CwstabError as exc:
        raise ExportError(f"{where}: settings: {exc}") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as exc:
        raise ExportError(f"{where}: missing or malformed entry ({type(exc).__name__}: {exc})") from None
    return LoadedDesign(design, settings, str(doc["content_hash"]), doc)


def load_design(path: Path) -> LoadedDesign:
    """Read a design.json (format and content hash checked) back into the design and its settings."""
    return design_from_json(read_design_json(path), str(path))
