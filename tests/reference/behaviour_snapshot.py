"""Snapshot of what ``make report``, ``cwstab compare`` and ``cwstab sweep`` compute: a move must change nothing.

Six parts, each run through the steps the command line runs (:mod:`cwstab.steps`), in this process:

``identify``  make report's ``cwstab identify data/*.csv --validate data/validation.csv``: every number of model.toml
``design``    ``cwstab design model.toml``: every number of design.json (gains, QP data, observer, review, settings)
``compare``   the default ``cwstab compare`` (nominal wing, every scenario × registered controller, the torque study)
``report``    make report's ``cwstab compare --design DIR --limit`` (the identified model's design, the limits)
``c``         ``cwstab compare --design DIR --c`` (the controllers the C export implements, gcc, through ctypes)
``sweep``     ``cwstab sweep --model model.toml --samples 2000`` (seed 0, the default scenarios and controllers)

Per run every trajectory of :class:`~cwstab.simulate.closed_loop.SimResult` (``theta``, ``theta_meas``, ``tip``,
``tau_cmd``, ``tau_applied``, ``tau_w``, ``tau_w_hat``, ``t``, ``edges``, the sensor channels) and every metric of
metrics.csv; per sweep every column of the 2000-sample table per (scenario, controller) and every number of the
summary. Wall-clock figures (``step_ns``, ``step_ms_median``, ``step_ms_p99``) are left out. An array is kept as its
fingerprint (:func:`fingerprint`: length, NaN/±inf counts, sum, sum of squares, index-weighted sum, min, max and
:data:`N_SAMPLES` evenly spaced entries); :func:`compare` allows :data:`RTOL` relative to the array's largest
magnitude (its square for the sum of squares), a scalar :data:`RTOL` relative to itself, with the absolute floor
:data:`ATOL` (an exact zero must stay zero); the counts must be equal.

The settings are pinned (:data:`PINNED`, the defaults at commit aa1b58d, written to a config file every step
reads), so a later change of a default does not move the golden. Left out of the pin: the keys whose defaults
scale with the plant (``cwstab.config.scale.SCALED_KEYS``, resolved for the model as ``make report`` does) and
the IMU σ (the identified one of model.toml is chosen as ``cwstab design`` chooses it; setting it would change
that choice).

``python tests/reference/behaviour_snapshot.py``           writes ``build/behaviour_snapshot.json`` (all parts)
``python tests/reference/behaviour_snapshot.py --golden``  also writes ``tests/reference/behaviour_golden.json``
``python tests/reference/behaviour_snapshot.py --check``   compares all parts with the golden (≈ 60 s CPU)
``python tests/reference/behaviour_snapshot.py --check build/behaviour_snapshot.json``  ... with an earlier snapshot

``tests/test_behaviour_snapshot.py`` recomputes a cheaper selection (``quick``: every run but the cvxpy
constrained MPC's on one scenario, :data:`QP_SCENARIO`, the limit of that scenario, the sweep's
:data:`QUICK_SWEEP` groups) and compares it with
the golden: each run and each sweep group is independent of the others in its command, so the selection's
numbers are the full command's.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SNAPSHOT = ROOT / "build" / "behaviour_snapshot.json"
GOLDEN = Path(__file__).with_name("behaviour_golden.json")
DATA = ROOT / "data"

RTOL = 1e-12
"""Allowed change relative to an array's largest magnitude (a scalar's own magnitude)."""
ATOL = 1e-300
"""Absolute floor of the allowed change (so an exact zero must stay an exact zero)."""
N_SAMPLES = 4
"""Evenly spaced entries kept per array (on top of the sums, min and max)."""
SWEEP_SAMPLES = 2000
PARTS = ("identify", "design", "compare", "report", "c", "sweep")
TIMING = frozenset({"step_ns", "step_ms_median", "step_ms_p99"})
"""Wall-clock figures: never the same twice, left out."""
IN_METRICS = frozenset({"Ts", "arm_m", "tau_max", "qp_fallbacks", "rejected_samples", "sensor_failures"})
"""A SimResult's numbers kept elsewhere (metrics.csv, design.json): left out of the run to keep the golden small."""
QP_SCENARIO = "step_30lb"
"""The one scenario the quick selection runs the cvxpy constrained MPC on (it saturates; the torque study's)."""
QUICK_SWEEP = ("step_30lb",)
"""The sweep scenarios of the quick selection (all three controllers; the turbulence groups cost 3-5 s each)."""

PINNED: dict[str, dict[str, Any]] = {  # Settings().to_dict() at aa1b58d, without SCALED_KEYS and imu_sigma_deg
    "wing": {"span_m": 11.0, "tau_max_Nm": 800.0},
    "noise": {"seed": 0},
    "observer": {"method": "place", "disturbance": "constant"},
    "mpc": {
        "Np": 30,
        "terminal_weight": 20.0,
        "slack_penalty": 100.0,
        "qp_backend": "cvxpy",
        "cvxpy_solver": "CLARABEL",
        "blocks": [1, 1, 2, 3, 5, 8, 10],
        "qp_iter_cap": 100,
        "constraint_horizon": 8,
    },
    "wind": {"ref_speed_kmh": 8.0, "ref_weight_lb": 15.0},
    "sim": {"substeps": 20, "plant": "simple"},
    "motors": {
        "thrust_coeff": 0.0004,
        "inertia_kgm2": 0.012,
        "torque_constant": 0.08,
        "viscous_friction": 0.0002,
        "drag_coeff": 1.2e-05,
        "resistance_ohm": 0.1,
        "inductance_H": 0.0002,
        "v_max": 56.0,
        "idle_speed_rad_s": 100.0,
        "comm_delay_s": 0.85,
    },
    "safety": {
        "theta_bound_rad": 1.5707963267948966,
        "innovation_gate_sigma": 25.0,
        "reacquire_samples": 5,
        "stale_samples": -1,
        "reading_quantum_rad": 0.00017453292519943294,
    },
    "sweep": {
        "seed": 0,
        "source": "covariance",
        "scenarios": ["step_15lb", "step_30lb", "turbulence"],
        "controllers": ["pid", "mpc_unconstrained", "mpc_constrained"],
        "motor_spread": 0.0,
    },
}

Snap = dict[str, dict[str, Any]]
"""``{"arrays": key → fingerprint, "scalars": key → number}``."""


FIELDS = ("n", "NaN", "+inf", "-inf", "sum", "sum of squares", "index-weighted sum", "min", "max")
"""The fingerprint's entries before the samples."""


def empty() -> Snap:
    """A snapshot with nothing in it."""
    return {"arrays": {}, "scalars": {}}


def fingerprint(x: Any) -> list[float]:
    """[n, #NaN, #+inf, #-inf, sum, sum of squares, Σ (i/n)·x_i, min, max, N_SAMPLES entries] (of the finite ones)."""
    a = np.asarray(x, dtype=float).ravel()
    n = a.size
    fin = np.isfinite(a)
    f = np.where(fin, a, 0.0)
    w = np.arange(n) / max(n, 1)
    lo, hi = (float(a[fin].min()), float(a[fin].max())) if fin.any() else (math.nan, math.nan)
    idx = np.unique(np.linspace(0, n - 1, N_SAMPLES).round().astype(int)) if n else np.array([], dtype=int)
    counts = [n, int(np.isnan(a).sum()), int((a == np.inf).sum()), int((a == -np.inf).sum())]
    return [*map(float, counts), float(f.sum()), float((f * f).sum()), float(f @ w), lo, hi, *map(float, a[idx])]


def _number(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating | bool | np.bool_)


def _numbers(node: Any) -> list[float] | None:
    """The numbers of a (nested) list in order, or None if anything else is in it."""
    out: list[float] = []
    for v in node:
        if isinstance(v, list | tuple):
            inner = _numbers(v)
            if inner is None:
                return None
            out += inner
        elif _number(v):
            out.append(float(v))
        else:
            return None
    return out


def _add_tree(snap: Snap, prefix: str, node: Any) -> None:
    """Every number of a JSON/TOML tree: a nested numeric list as one array, a number as a scalar (texts left out)."""
    if isinstance(node, Mapping):
        for k, v in node.items():
            if k not in ("content_hash", "settings_digest", "source"):  # hashes of the text, paths
                _add_tree(snap, f"{prefix}/{k}", v)
    elif isinstance(node, list | tuple):
        flat = _numbers(node) if node else None
        if flat is not None:
            snap["arrays"][prefix] = fingerprint(flat)
        else:
            for i, v in enumerate(node):
                _add_tree(snap, f"{prefix}/{i}", v)
    elif _number(node):
        snap["scalars"][prefix] = float(node)


def _add_run(snap: Snap, prefix: str, res: Any) -> None:
    """Every array and number of a SimResult (its sensor channels included), timing left out."""
    for f in fields(res):
        v = getattr(res, f.name)
        if f.name in TIMING or f.name in IN_METRICS:
            continue
        if isinstance(v, np.ndarray):
            snap["arrays"][f"{prefix}/{f.name}"] = fingerprint(v)
        elif _number(v):
            snap["scalars"][f"{prefix}/{f.name}"] = float(v)
        elif isinstance(v, Mapping):
            for ch, sig in v.items():
                for g in fields(sig) if is_dataclass(sig) else ():
                    arr = getattr(sig, g.name)
                    if isinstance(arr, np.ndarray):
                        snap["arrays"][f"{prefix}/{f.name}/{ch}/{g.name}"] = fingerprint(arr)


def add_compare(snap: Snap, part: str, result: Any) -> None:
    """Runs, metrics.csv, the torque study, the limits and the ratios to them of a CompareResult."""
    for sc, c, m in result.rows():
        _add_run(snap, f"{part}/{sc}/{c}", result.runs[(sc, c)])
        for k, v in m.row().items():
            if k not in TIMING:
                snap["scalars"][f"{part}/{sc}/{c}/metrics/{k}"] = float(v)
    if result.study is not None:
        for (r, c), m in result.study.metrics.items():
            for k, v in m.row().items():
                if k not in TIMING:
                    snap["scalars"][f"{part}/study/{r!r}/{c}/{k}"] = float(v)
    for lim in result.limits:
        for i, e in enumerate(lim.edges):
            _add_tree(snap, f"{part}/limit/{lim.scenario}/{i}", {f.name: getattr(e, f.name) for f in fields(e)})
    for (sc, c), (settle, peak) in result.ratios().items():
        snap["scalars"][f"{part}/{sc}/{c}/ratio/settle"] = float(settle)
        snap["scalars"][f"{part}/{sc}/{c}/ratio/peak"] = float(peak)


def _add_sweep(snap: Snap, result: Any) -> None:
    """Every column of the sweep table per (scenario, controller) and every number of the summary."""
    df = result.table
    for (sc, c), g in df.groupby(["scenario", "controller"], sort=False):
        for col in g.columns:
            if col not in TIMING and col not in ("scenario", "controller") and g[col].dtype.kind in "biuf":
                snap["arrays"][f"sweep/{sc}/{c}/{col}"] = fingerprint(g[col].to_numpy(dtype=float))
    for _, row in result.summary.iterrows():
        for col, v in row.items():
            if str(col) not in TIMING and _number(v):
                snap["scalars"][f"sweep/summary/{row['scenario']}/{row['controller']}/{col}"] = float(v)


def write_config(path: Path, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write the pinned settings (with ``overrides`` per section) as a config TOML; its path."""
    doc = {s: {**t, **(overrides or {}).get(s, {})} for s, t in PINNED.items()}
    doc.update({s: dict(t) for s, t in (overrides or {}).items() if s not in doc})

    def value(v: Any) -> str:
        return json.dumps(v) if not isinstance(v, float) else repr(v)

    lines = [line for s, t in doc.items() for line in (f"[{s}]", *(f"{k} = {value(v)}" for k, v in t.items()), "")]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def identify_and_design(work: Path, config: Path) -> tuple[Path, Path]:
    """make report's model and design steps in ``work``: (model.toml, the design directory)."""
    from cwstab.config import load_settings
    from cwstab.identify import IdentSettings
    from cwstab.steps.design import design_step
    from cwstab.steps.identify import identify_step

    logs = sorted(p for p in DATA.glob("*.csv") if not p.name.startswith("validation"))
    settings = load_settings(config)
    ident = IdentSettings(arm_m=settings.wing.arm_m)  # the CLI's defaults (cwstab/cli/identify.py)
    model = work / "model.toml"
    identify_step(logs, ident, validate=sorted(DATA.glob("validation*.csv")), out=model, sensors=settings.sensors)
    design_step(model, config, None, work / "design")
    return model, work / "design"


def prepare(work: Path) -> Path:
    """The pinned config (``pinned.toml``), ``model.toml`` and ``design/`` of make report's first steps in ``work``.

    :func:`compute` reads them (``prepared=work``) instead of making its own: several computations share one
    identify and design (about 1 s of CPU each). Returns ``work``.
    """
    identify_and_design(work, write_config(work / "pinned.toml"))
    return work


def compute(
    parts: Iterable[str] = PARTS,
    quick: bool = False,
    overrides: Mapping[str, Any] | None = None,
    prepared: Path | None = None,
) -> Snap:
    """The fingerprints of ``parts`` with the current code (``quick``: the selection of the module docstring).

    ``prepared``: a directory made by :func:`prepare` (the pinned settings, no ``overrides``), read only.
    """
    import tomllib

    from cwstab.controllers.registry import CONTROLLER_NAMES
    from cwstab.steps.compare import CompareRequest, compare_step
    from cwstab.steps.sweep import SweepRequest, sweep_step
    from cwstab.verify.ctypes_controller import COMPILED_NAMES

    parts = tuple(parts)
    snap = empty()
    cheap = [c for c in CONTROLLER_NAMES if c != "mpc_constrained"]
    with tempfile.TemporaryDirectory(prefix="cwstab-snapshot-") as tmp:
        work = Path(tmp)
        if prepared is None:
            config = write_config(work / "pinned.toml", overrides)
            model, design = identify_and_design(work, config)
        elif overrides:
            raise ValueError("a prepared model and design are the pinned settings': no overrides")
        else:
            config, model, design = prepared / "pinned.toml", prepared / "model.toml", prepared / "design"
        if "identify" in parts:
            _add_tree(snap, "identify", tomllib.loads(model.read_text(encoding="utf-8")))
        if "design" in parts:
            _add_tree(snap, "design", json.loads((design / "design.json").read_text(encoding="utf-8")))
        for part in ("compare", "report", "c"):
            if part not in parts:
                continue
            base = {
                "compare": CompareRequest(config=config, workers=1),
                "report": CompareRequest(design_dir=design, limit=True, workers=1),
                "c": CompareRequest(design_dir=design, compiled=True, controllers=list(COMPILED_NAMES), workers=1),
            }[part]
            if not quick:
                requests = [base]
            elif part == "c":  # one MPC at a time: no torque study (its runs are the report part's Python ones)
                requests = [_with(base, controllers=[c]) for c in COMPILED_NAMES]
            else:  # the cvxpy constrained MPC (1-3 s a run) on one scenario only, no torque study
                one = _with(base, controllers=["mpc_constrained"], scenarios=[QP_SCENARIO])
                requests = [_with(base, controllers=cheap, limit=False), one]
            for req in requests:
                add_compare(snap, part, compare_step(req).result)
        if "sweep" in parts:
            scen = list(QUICK_SWEEP) if quick else None
            sw = SweepRequest(
                out=None, model_path=model, config=config, samples=SWEEP_SAMPLES, workers=1, scenarios=scen
            )
            _add_sweep(snap, sweep_step(sw).result)
    return snap


def _with(req: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(req, **changes)


def compare(new: Snap, old: Snap, rtol: float = RTOL) -> list[str]:
    """Keys of ``new`` missing in ``old`` or differing beyond the tolerance (see the module docstring)."""
    bad = []
    for k, a in new["scalars"].items():
        b = old["scalars"].get(k)
        if b is None:
            bad.append(f"{k}: not in the golden")
        elif not (a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= rtol * abs(b) + ATOL):
            bad.append(f"{k}: {a!r} != {b!r} (relative {abs(a - b) / max(abs(b), ATOL):.3g})")
    for k, fa in new["arrays"].items():
        fb = old["arrays"].get(k)
        if fb is None:
            bad.append(f"{k}: not in the golden")
            continue
        x, y = np.asarray(fa, dtype=float), np.asarray(fb, dtype=float)
        if x.shape != y.shape or not np.array_equal(x[:4], y[:4]):
            bad.append(f"{k}: length or NaN/inf counts {x[:4].tolist()} != {y[:4].tolist()}")
            continue
        scale = np.nanmax(np.abs(y[[7, 8]]), initial=0.0) if y.size > 8 else 0.0
        tol = np.full(y.size, rtol * scale + ATOL)
        tol[5] = rtol * scale * scale + ATOL
        tol[:4] = 0.0
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        with np.errstate(invalid="ignore"):
            ok = same | (np.abs(x - y) <= tol)
        if not ok.all():
            i = int(np.argmin(ok))
            what = FIELDS[i] if i < len(FIELDS) else f"sample {i - len(FIELDS)}"
            rel = abs(float(x[i]) - float(y[i])) / max(scale ** (2 if i == 5 else 1), ATOL)
            bad.append(f"{k}: {what} {float(x[i])!r} != {float(y[i])!r} ({rel:.3g} of the array's scale {scale:.3g})")
    return bad


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a/b/c": v}`` → ``{"a": {"b": {"c": v}}}``."""
    tree: dict[str, Any] = {}
    for key, v in flat.items():
        *path, leaf = key.split("/")
        node = tree
        for p in path:
            node = node.setdefault(p, {})
        node[leaf] = v
    return tree


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """The inverse of :func:`_nest`."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}/{k}" if prefix else k
        out.update(_flatten(v, key) if isinstance(v, Mapping) else {key: v})
    return out


def _dump(node: Any, indent: int = 0) -> str:
    """JSON with one line per leaf (a fingerprint, a reference or a number), nested keys indented."""
    if not isinstance(node, Mapping):
        return json.dumps(node, separators=(",", ":"))
    pad = " " * (indent + 1)
    items = [f"{pad}{json.dumps(k)}:{_dump(v, indent + 1)}" for k, v in node.items()]
    return "{\n" + ",\n".join(items) + "}"


def read_golden(path: Path = GOLDEN) -> Snap:
    """The committed golden (``{"arrays", "scalars"}``, flat keys; a fingerprint stored once, referenced after)."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    arrays = _flatten(doc["arrays"])
    arrays = {k: arrays[v[1:]] if isinstance(v, str) else v for k, v in arrays.items()}
    return {"arrays": arrays, "scalars": _flatten(doc["scalars"])}


def _digits(x: float) -> float:
    """``x`` to 16 significant digits (an error <= 5e-17 relative: on a 2000-sample sum a tenth of the tolerance)."""
    return float(f"{x:.16g}")


def write(path: Path, snap: Snap) -> None:
    """Write ``snap`` as nested JSON; an array fingerprint equal to an earlier one is written as ``"=<its key>"``."""
    seen: dict[tuple[float, ...], str] = {}
    arrays: dict[str, Any] = {}
    for k, v in sorted(snap["arrays"].items()):
        fp = tuple(v)
        arrays[k] = f"={seen[fp]}" if fp in seen else [int(x) for x in v[:4]] + [_digits(x) for x in v[4:]]
        seen.setdefault(fp, k)
    head = {"rtol": RTOL, "atol": ATOL, "n_samples": N_SAMPLES, "sweep_samples": SWEEP_SAMPLES}
    scalars = {k: _digits(v) for k, v in sorted(snap["scalars"].items())}
    doc = {**head, "arrays": _nest(arrays), "scalars": _nest(scalars)}
    path.write_text(_dump(doc) + "\n", encoding="utf-8")


def main(argv: list[str]) -> int:
    """Write or check the snapshot (see the module docstring)."""
    snap = compute()
    if "--check" in argv:
        i = argv.index("--check")
        against = Path(argv[i + 1]) if i + 1 < len(argv) and not argv[i + 1].startswith("--") else GOLDEN
        gold = read_golden(against)
        bad = compare(snap, gold)
        missing = [f"{k}: not recomputed" for kind in ("arrays", "scalars") for k in gold[kind] if k not in snap[kind]]
        n = len(snap["arrays"]) + len(snap["scalars"])
        print("\n".join(bad + missing) if bad or missing else f"{n} fingerprints equal to {against} to {RTOL:g}")
        return 1 if bad or missing else 0
    SNAPSHOT.parent.mkdir(exist_ok=True)
    write(SNAPSHOT, snap)
    print(f"wrote {SNAPSHOT} ({len(snap['arrays'])} arrays, {len(snap['scalars'])} scalars)")
    if "--golden" in argv:
        write(GOLDEN, snap)
        print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
