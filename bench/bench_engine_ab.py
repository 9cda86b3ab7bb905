"""The batched engine's throughput of this tree against another cwstab source tree, measured side by side.

Run: ``.venv/bin/python bench/bench_engine_ab.py --before DIR`` where DIR holds an older ``cwstab/`` (e.g.
``mkdir /tmp/old && git archive 645c0e1 cwstab | tar -x -C /tmp/old``; ``--after DIR2`` measures a second
archive instead of this checkout, so that editing the checkout during a run does not change what is measured).
Each side runs in its own process (``PYTHONPATH`` selects the tree), alternated ``--rounds`` times: the PID and
the unconstrained MPC on 2 000 plants, the constrained MPC (DAQP) on 200, ``step_15lb`` on the nominal wing
±10 %, BLAS limited to one thread.
The figure is closed-loop steps per second of the process's own CPU time (best of 3 within a run, best over
the rounds), which a second job on the machine disturbs far less than wall time. Without ``--before`` only
this tree is measured. (Issue 18: "no slower" after the controller families moved into their folders.)

Each side's process prints the ``cwstab/__init__.py`` it imported (``-P``: no working directory or script
directory at the head of ``sys.path``, and ``-P`` is handed on to the compare's worker processes), so a run
that measured one tree twice shows it. ``--compare`` also times the default ``cwstab compare --out TMP`` of each
side (a fresh interpreter, run from a temporary directory; wall time and the CPU time of it and its worker
processes, ``resource.getrusage(RUSAGE_CHILDREN)``), alternated with the engine runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = (("pid", 2000), ("mpc_unconstrained", 2000), ("mpc_constrained", 200))
"""(controller, plants) measured."""


def measure() -> dict[str, float]:
    """Closed-loop steps per CPU second of each case in this process's cwstab."""
    import numpy as np
    from threadpoolctl import threadpool_limits

    from cwstab.config import Settings
    from cwstab.design.bundle import design_estimation_mpc
    from cwstab.model import RollModel
    from cwstab.simulate.batch import PlantBatch, run_batch
    from cwstab.simulate.scenarios import select_scenarios

    base = Settings()
    s = dataclasses.replace(base, mpc=dataclasses.replace(base.mpc, qp_backend="daqp"))
    m = RollModel.nominal()
    design = design_estimation_mpc(m, s)
    sc = select_scenarios(s, ["step_15lb"])[0]
    rng = np.random.default_rng(0)
    out: dict[str, float] = {}
    for name, n in CASES:
        f = 1 + 0.1 * rng.standard_normal((n, 3))
        kw = {"Ts": s.mpc.Ts} if "Ts" in PlantBatch.__dataclass_fields__ else {}
        plants = PlantBatch(J=m.J * f[:, 0], K=m.K * f[:, 1], B=m.B * f[:, 2], Td=np.full(n, m.delay), **kw)
        best = float("inf")
        with threadpool_limits(1):
            for _ in range(3):
                t0 = time.process_time()
                res = run_batch(name, m, s, plants, sc, np.arange(n), design=design)
                best = min(best, time.process_time() - t0)
        out[name] = n * res.t.size / best
    return out


def _env(tree: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    return env


def run_side(tree: Path | None) -> tuple[str, dict[str, float]]:
    """``(the cwstab/__init__.py imported, measure())`` in a fresh process on ``tree`` (None: this checkout's)."""
    code = (
        "import json, sys; sys.path.insert(0, %r); from bench_engine_ab import measure; import cwstab; "
        "print(json.dumps([cwstab.__file__, measure()]))"
    )
    # -P: no working directory at the head of sys.path, else a run from the repo root imports its cwstab/ on both sides
    proc = subprocess.run(
        [sys.executable, "-P", "-c", code % str(Path(__file__).parent)],
        env=_env(tree),
        capture_output=True,
        text=True,
        check=True,
    )
    where, rates = json.loads(proc.stdout.strip().splitlines()[-1])
    return str(where), {k: float(v) for k, v in rates.items()}


def compare_side(tree: Path | None) -> tuple[float, float]:
    """``(wall s, CPU s)`` of the default ``cwstab compare --out TMP`` on ``tree``, its worker processes included."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-P", "-c", "from cwstab.cli import main; main()", "compare", "--out", f"{tmp}/out"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, env=_env(tree), cwd=tmp, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    """Print the best steps/s of each side and their ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, help="a directory holding the older cwstab/ package")
    ap.add_argument("--after", type=Path, help="a directory holding the newer cwstab/ (default: this checkout's)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--compare", action="store_true", help="also time the default `cwstab compare --out` per side")
    args = ap.parse_args()
    sides: dict[str, Path | None] = {"after": args.after}
    if args.before is not None:
        sides = {"before": args.before, "after": args.after}
    best: dict[str, dict[str, float]] = {k: {} for k in sides}
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in sides}
    for _ in range(args.rounds):
        for key, tree in sides.items():
            where, rates = run_side(tree)
            print(f"{key}: {where}", flush=True)
            for name, v in rates.items():
                best[key][name] = max(best[key].get(name, 0.0), v)
            if args.compare:
                runs[key].append(compare_side(tree))
                print(f"{key}: cwstab compare {runs[key][-1][0]:.1f} s wall, {runs[key][-1][1]:.1f} s CPU", flush=True)
    for name, _ in CASES:
        row = "  ".join(f"{key} {best[key][name] / 1e6:.3g} M" for key in sides)
        ratio = f"  after/before {best['after'][name] / best['before'][name]:.3f}" if "before" in best else ""
        print(f"{name:<18} {row} steps per CPU s{ratio}")
    if args.compare:
        for what, j in (("wall", 0), ("CPU", 1)):
            row = "  ".join(f"{key} {min(r[j] for r in runs[key]):.1f} s" for key in sides)
            ratio = ""
            if "before" in runs:
                ratio = f"  after/before {min(r[j] for r in runs['after']) / min(r[j] for r in runs['before']):.3f}"
            print(f"{'compare ' + what:<18} {row} (least of {args.rounds}){ratio}")


if __name__ == "__main__":
    main()
