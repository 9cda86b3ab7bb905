"""Snapshot of the review's and the sweep's linear loop matrices, to check that deriving them changes nothing.

The 60 comparison cases are every registered controller (4) × three observer designs (pole placement,
the ramp wind model, the Kalman gain) × five plants (the design model and four off-nominal ones:
J, K, B scaled, the delay moved by whole and half samples). On top: the MPC review's margins and
robustness grid, and the PID / ``pid_ff`` spectral radii on the robustness grid's plants.

The settings are pinned here (the values of the defaults when the snapshot was taken), so a change
of the defaults elsewhere does not move the golden.

``python tests/reference/loop_snapshot.py``            writes ``build/loop_snapshot.npz`` (every matrix)
``python tests/reference/loop_snapshot.py --golden``   also writes ``tests/reference/loop_golden.npz``
``python tests/reference/loop_snapshot.py --check``    compares the current code with ``build/loop_snapshot.npz``

The golden holds, per case, ``M @ v`` for a fixed vector ``v`` (a fingerprint of every row and column
of M: a few kB instead of the matrices) and the spectral radius; ``tests/test_loop_realisation.py``
recomputes them with the current code and compares to 1e-12 relative. It was written by the
hand-built loop rows of ``design/loop.py`` and ``sweep/stability.py`` (commit 645c0e1, before they were
replaced by the interconnection of the families' realisations).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from cwstab.config import MPCSettings, ObserverSettings, PIDSettings, Settings
from cwstab.controllers.registry import CONTROLLER_NAMES
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.loop import spectral_radii
from cwstab.design.margins import GRID_FACTORS, GRID_TD_OFFSETS, delay_margin, gain_margins, robustness_grid
from cwstab.model import RollModel
from cwstab.simulate.batch import PlantBatch
from cwstab.validate import FloatArray

ROOT = Path(__file__).resolve().parents[2]
SNAPSHOT = ROOT / "build" / "loop_snapshot.npz"
GOLDEN = Path(__file__).with_name("loop_golden.npz")

PLANTS = (  # (J, K, B factors, delay offset in samples)
    (1.0, 1.0, 1.0, 0.0),
    (1.3, 0.8, 1.0, 0.0),
    (1.0, 1.2, 0.7, 0.5),
    (0.8, 1.0, 1.1, -1.0),
    (1.1, 1.1, 1.3, 1.5),
)
VARIANTS = ("place", "ramp", "kalman")


def settings(variant: str) -> Settings:
    """The pinned settings of one observer variant."""
    s = Settings()
    obs = ObserverSettings(method="place", poles=(0.65, 0.7, 0.75), wind_filter_tau_s=0.3)
    if variant == "ramp":
        obs = ObserverSettings(poles=(0.7, 0.75, 0.8, 0.85), disturbance="ramp", rate_tau_s=2.0, wind_filter_tau_s=0.3)
    elif variant == "kalman":
        obs = ObserverSettings(method="kalman", Q=(1e-4, 0.15, 3e8), R=0.01, wind_filter_tau_s=0.3)
    mpc = MPCSettings(Ts=0.1, Np=30, q_theta=1.0, r_torque=1.0, terminal_weight=20.0, blocks=(1, 1, 2, 3, 5, 8, 10))
    pid = PIDSettings(Ts=0.1, Kp=3200.0, Ki=1200.0, Kd=700.0, filter_tau_s=0.2)
    return dataclasses.replace(s, observer=obs, mpc=mpc, pid=pid)


def plants(model: RollModel, Ts: float, points: tuple[tuple[float, float, float, float], ...]) -> PlantBatch:
    """The sweep's plant batch (J, K, B, Td) of ``points``."""
    p = np.asarray(points, dtype=float)
    return PlantBatch(model.J * p[:, 0], model.K * p[:, 1], model.B * p[:, 2], model.delay + p[:, 3] * Ts)


def grid_plants(model: RollModel, Ts: float) -> PlantBatch:
    """The robustness grid's plants (J, K, B × GRID_FACTORS, Td + GRID_TD_OFFSETS samples, delay >= 0)."""
    f = GRID_FACTORS
    pts = [(a, b, c, o) for a in f for b in f for c in f for o in GRID_TD_OFFSETS if model.delay + o * Ts >= -1e-12]
    return plants(model, Ts, tuple(pts))


def loop_of(name: str, design: EstimationMPCDesign, s: Settings, pb: PlantBatch) -> FloatArray:
    """The stacked loop matrices (N, m, m) of controller ``name`` on the plants ``pb`` (the current code)."""
    from cwstab.sweep.stability import loop_matrices_of

    return loop_matrices_of(name, design, s, pb)


def fingerprint(M: FloatArray) -> FloatArray:
    """``M @ v`` with the fixed vector ``v_i = cos(0.7 i + 0.3)`` (stacked: (N, m))."""
    v = np.cos(0.7 * np.arange(M.shape[-1]) + 0.3)
    return np.asarray(M @ v, dtype=float)


def compute() -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    """(every matrix and number, the golden fingerprints) of the current code."""
    model = RollModel.nominal()
    full: dict[str, FloatArray] = {}
    gold: dict[str, FloatArray] = {}
    for variant in VARIANTS:
        s = settings(variant)
        design = design_estimation_mpc(model, s)
        pb = plants(model, design.Ts, PLANTS)
        for name in CONTROLLER_NAMES:
            M = loop_of(name, design, s, pb)
            for i in range(M.shape[0]):
                key = f"{variant}/{name}/{i}"
                full[key] = M[i]
                gold[key + "/Mv"] = fingerprint(M[i])
            gold[f"{variant}/{name}/radius"] = spectral_radii(M)
            grid = grid_plants(model, design.Ts)
            r = spectral_radii(loop_of(name, design, s, grid))
            full[f"{variant}/{name}/grid_radius"] = r
            gold[f"{variant}/{name}/grid_radius_max"] = np.array([r.max()])
            gold[f"{variant}/{name}/grid_radius_fp"] = np.array([r @ np.cos(0.3 * np.arange(r.size))])
        up, dn = gain_margins(design)
        dm_s, dm_n = delay_margin(design)
        review = np.array([up, dn, dm_s, float(dm_n), robustness_grid(design).worst_radius])
        full[f"{variant}/review"] = review
        gold[f"{variant}/review"] = review
    return full, gold


def write_golden(gold: dict[str, FloatArray]) -> None:
    """Write the golden as three arrays (keys, sizes, values: one npz member each keeps it small)."""
    keys = sorted(gold)
    values = np.concatenate([np.ravel(gold[k]) for k in keys])
    sizes = np.array([np.size(gold[k]) for k in keys])
    np.savez_compressed(GOLDEN, keys=np.array(keys), sizes=sizes, values=values)


def read_golden() -> dict[str, FloatArray]:
    """The golden written by :func:`write_golden`, key → flat array."""
    with np.load(GOLDEN) as f:
        keys, sizes, values = list(f["keys"]), f["sizes"], f["values"]
    ends = np.cumsum(sizes)
    return {str(k): values[e - n : e] for k, n, e in zip(keys, sizes, ends, strict=True)}


def compare(a: dict[str, FloatArray], b: dict[str, FloatArray], rtol: float = 1e-12) -> list[str]:
    """Keys whose arrays differ by more than ``rtol`` relative to their largest entry (or are missing)."""
    bad = []
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b or np.shape(a[k]) != np.shape(b[k]):
            bad.append(f"{k}: missing or shape")
            continue
        x, y = np.asarray(a[k]), np.asarray(b[k])
        same = x == y  # also the infinite margins
        with np.errstate(invalid="ignore"):
            diff = np.abs(x - y)
        scale = max(float(np.max(np.abs(y[np.isfinite(y)]), initial=0.0)), 1e-300)
        err = float(np.max(np.where(same, 0.0, diff), initial=0.0)) / scale
        if not err <= rtol:
            bad.append(f"{k}: relative error {err:.3g}")
    return bad


def main(argv: list[str]) -> int:
    """Write or check the snapshot (see the module docstring)."""
    full, gold = compute()
    if "--check" in argv:
        with np.load(SNAPSHOT) as f:
            old = {k: f[k] for k in f.files}
        bad = compare(full, old)
        print("\n".join(bad) if bad else f"{len(old)} arrays equal to {SNAPSHOT} to 1e-12")
        return 1 if bad else 0
    SNAPSHOT.parent.mkdir(exist_ok=True)
    np.savez_compressed(SNAPSHOT, **full)  # type: ignore[arg-type]
    print(f"wrote {SNAPSHOT} ({len(full)} arrays)")
    if "--golden" in argv:
        write_golden(gold)
        print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
