"""Issue 21's performance criteria, side by side: today's default against the chosen angle + gyro @ 100 Hz design.

``python bench/bench_sensors_criteria.py [--quick]`` (``make bench``): the nominal wing, the constrained MPC
(DAQP), angle σ 0.1° per sample, the PX4 gyro 0.0313 °/s per sample at 100 Hz. The chosen design is
``examples/gyro_100hz.toml`` (found by ``bench/sensors_search.py``, docs/control.md). Per scenario: the default's
settle, the chosen design's, the target (15 % shorter on the step-like scenarios, 10 % on the cosine gust), the
causal limit of the set "angle + rate @ IMU rate" at the default's chatter (:data:`LIMITS`, measured by
``bench/sensors_limits.py``, docs/limit.md), the ratio to it and the verdict:

* ``met`` — no longer than the target and than 1.15 × the limit;
* ``out of reach`` — the limit itself is above the target, so no linear controller meets it: the criterion is
  1.05 × the limit instead (met / not met);
* ``not met`` — otherwise (naming which of the two is not met).

and the joint verdict: each limit is its own scenario's best controller, not jointly reachable by one, so the
column "joint verdict" judges against :data:`JOINT_R`, the least r with ONE linear controller within r × every
limit (``bench/sensors_joint_limit.py``): "met at 1.15×", or, when r* > 1.15, "out of reach jointly: judged at
1.05 × r* × limit = X s: met / not met".

Then the torque chatter (std of the command over the last 15 s of the 15 lb step) against the default's, and the
tuning grid (J, K, B ±10 %, Td ±1 sample): unstable plants, gain and delay margins. ``--quick``: the 15 lb step
and the grid only (a few seconds; what tests/test_sensors_criteria.py checks). ``--seeds N``: the settles over
the IMU-noise seeds 0 … N−1 instead (median and worst per scenario, both designs): one seed's settle is partly
luck (the band is the noise floor). ``--config FILE``: another design than examples/gyro_100hz.toml.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cwstab.compare.run import run_compare
from cwstab.config import Settings, load_settings
from cwstab.design.bundle import design_estimation_mpc
from cwstab.design.margins import delay_margin, gain_margins, robustness_grid
from cwstab.model import RollModel

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "gyro_100hz.toml"
CONTROLLER = "mpc_constrained"
SCENARIOS = ("step_15lb", "step_25lb", "step_30lb", "square_gust_15lb", "wind_profile", "cosine_gust")
STEP_GAIN, COSINE_GAIN = 0.85, 0.90
LIMIT_FACTOR, OUT_OF_REACH_FACTOR = 1.15, 1.05
TUNING_FACTORS = (0.9, 1.0, 1.1)
TUNING_TD = (-1.0, 0.0, 1.0)
LIMITS: dict[str, tuple[float, float]] = {
    "step_15lb": (3.1, 2.0),
    "step_25lb": (3.1, 2.1),
    "step_30lb": (3.0, 2.2),
    "square_gust_15lb": (3.1, 2.0),
    "wind_profile": (3.1, 2.1),
    "cosine_gust": (5.5, 4.6),
}
"""Per scenario: the causal limit (s) of "angle @ control rate" and of "angle + rate @ IMU rate" at chatter
22.6 N·m (the default's), κ = 3, 200 / 20 taps: ``python bench/sensors_limits.py SCENARIO`` (docs/limit.md)."""
JOINT_R = 1.45
JOINT_OF = "all six"
"""The joint causal limit r* of "angle + rate @ IMU rate": the least r such that ONE linear controller (the same
chatter, κ, taps, band and τmax bound as :data:`LIMITS`) settles every one of :data:`JOINT_OF` within r × its own
limit (``python bench/sensors_joint_limit.py --scenarios all``, docs/limit.md "Joint limit")."""


def daqp(settings: Settings) -> Settings:
    """``settings`` on the DAQP QP path (the same QP as cvxpy's, faster)."""
    return replace(settings, mpc=replace(settings.mpc, qp_backend="daqp"))


def default() -> Settings:
    """Today's default design (pole placement on the 10 Hz angle)."""
    return daqp(Settings())


def chosen(path: Path = CONFIG) -> Settings:
    """The chosen angle + gyro @ 100 Hz design, as documented (examples/gyro_100hz.toml), or the config ``path``."""
    return daqp(load_settings(path))


def run(settings: Settings, name: str) -> tuple[float, float, float]:
    """Settle s (inf: none), peak tip m, chatter N·m (the command's std over the last 15 s) on ``name``."""
    r = run_compare(RollModel.nominal(), settings, scenarios=[name], controllers=[CONTROLLER], workers=1)
    m, res = r.metrics[(name, CONTROLLER)], r.runs[(name, CONTROLLER)]
    return m.settling_time_s, m.peak_tip_m, float(np.std(res.tau_cmd[res.t > res.t[-1] - 15.0]))


def review(settings: Settings) -> tuple[int, float, float, float]:
    """(unstable plants of the tuning grid, its worst spectral radius, upper gain margin, delay margin s)."""
    d = design_estimation_mpc(RollModel.nominal(), settings)
    g = robustness_grid(d, TUNING_FACTORS, TUNING_TD)
    return g.n_unstable, g.worst_radius, gain_margins(d)[0], delay_margin(d)[0]


def verdict(settle: float, target: float, limit: float | None) -> str:
    """The criterion's verdict for one scenario (module docstring), naming the part that fails."""
    t_ok = settle <= target + 1e-9
    if limit is None:
        return "met (target; no limit)" if t_ok else "not met (target; no limit)"
    if limit > target:
        ok = settle <= OUT_OF_REACH_FACTOR * limit + 1e-9
        return f"out of reach (1.05× of limit instead): {'met' if ok else 'not met'}"
    l_ok = settle <= LIMIT_FACTOR * limit + 1e-9
    if t_ok and l_ok:
        return "met"
    return f"not met (target {'met' if t_ok else 'not met'}; 1.15× limit {'met' if l_ok else 'not met'})"


def joint_verdict(settle: float, limit: float | None, r_star: float = JOINT_R) -> str:
    """The criterion judged against the joint limit: 1.15× of the scenario's own limit, or — when no one linear
    controller reaches 1.15× on all the scenarios together (r* > 1.15) — 1.05 × r* × its limit instead."""
    if limit is None:
        return "—"
    if settle <= LIMIT_FACTOR * limit + 1e-9:
        return "met at 1.15×"
    if not r_star > LIMIT_FACTOR:
        return f"not met at 1.15× (jointly reachable: r* = {r_star:.2f})"
    x = OUT_OF_REACH_FACTOR * r_star * limit
    ok = settle <= x + 1e-9
    return f"out of reach jointly: judged at 1.05 × r* × limit = {x:.2f} s: {'met' if ok else 'not met'}"


def main(quick: bool, path: Path = CONFIG) -> int:
    """Print the table (module docstring)."""
    t0 = time.perf_counter()
    names = ("step_15lb",) if quick else SCENARIOS
    base, ours = default(), chosen(path)
    print(f"chosen design: {path.name}; constrained MPC, DAQP, nominal wing")
    print(
        "| scenario | default s (its limit: angle @ 10 Hz) | chosen s | target s | limit s (angle + rate @ 100 Hz) | "
        f"chosen / limit | verdict | joint verdict (r* = {JOINT_R:.2f}, {JOINT_OF}) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    chatter = {}
    for sc in names:
        t_d, _, ch_d = run(base, sc)
        t_c, _, ch_c = run(ours, sc)
        if sc == "step_15lb":
            chatter = {"default": ch_d, "chosen": ch_c}
        target = (COSINE_GAIN if sc == "cosine_gust" else STEP_GAIN) * t_d
        lim0, lim = LIMITS.get(sc, (math.nan, math.nan))
        lim_v = lim if math.isfinite(lim) else None
        ratio = f"{t_c / lim:.2f}" if lim_v else "—"
        print(
            f"| {sc} | {t_d:.1f} ({lim0:.1f}) | {t_c:.1f} | {target:.2f} | {lim:.1f} | {ratio} | "
            f"{verdict(t_c, target, lim_v)} | {joint_verdict(t_c, lim_v)} |",
            flush=True,
        )
    print(
        f"\ntorque chatter (15 lb step, last 15 s): default {chatter['default']:.1f} N·m, chosen "
        f"{chatter['chosen']:.1f} N·m: {'met' if chatter['chosen'] <= chatter['default'] else 'not met'}"
    )
    for label, st in (("default", base), ("chosen", ours)):
        n, rad, gm, dm = review(st)
        print(
            f"{label}: tuning grid (J, K, B ±10 %, Td ±1 sample) {n} of 81 plants unstable (worst radius {rad:.4f}), "
            f"gain margin {gm:.2f}, delay margin {dm:.3g} s"
        )
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


def seeds(n: int, path: Path = CONFIG) -> int:
    """``--seeds N``: median and worst settle over the noise seeds 0 … n−1 of both designs per scenario."""
    t0 = time.perf_counter()
    print(f"settle over IMU-noise seeds 0-{n - 1} (median / worst), constrained MPC, nominal wing")
    print("| scenario | default median / worst s | chosen median / worst s | target s (of the seed-0 default) |")
    print("|---|---|---|---|")
    for sc in SCENARIOS:
        cells = []
        for st in (default(), chosen(path)):
            ts = [run(replace(st, noise=replace(st.noise, seed=k)), sc)[0] for k in range(n)]
            cells.append(f"{float(np.median(ts)):.1f} / {max(ts):.1f}")
        t_d = run(default(), sc)[0]
        target = (COSINE_GAIN if sc == "cosine_gust" else STEP_GAIN) * t_d
        print(f"| {sc} | {cells[0]} | {cells[1]} | {target:.2f} |", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    cfg = Path(args[args.index("--config") + 1]) if "--config" in args else CONFIG
    if "--seeds" in args:
        sys.exit(seeds(int(args[args.index("--seeds") + 1]), cfg))
    sys.exit(main("--quick" in args, cfg))
