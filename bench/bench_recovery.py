"""Re-acquisition after sensor faults, per controller and fault kind: the table docs/safety.md states.

Run: ``.venv/bin/python bench/bench_recovery.py`` (or ``make bench``). Every controller (PID,
PID+FF, unconstrained MPC, constrained MPC with DAQP) on ``step_15lb`` lengthened to 200 s
(nominal wing, default settings and noise, the same noise sequence in every run), one fault from
t = 12 s (in the transient of the 15 lb step at 10 s):

* ``nan 1s`` / ``nan 10s`` / ``nan 30s`` / ``nan 60s``: NaN readings for 1 s / 10 s / 30 s / 60 s;
* ``stuck 5s``: the reading frozen at its last value for 5 s (a frozen IMU);
* ``stuck 0.1 rad 5s``: the reading held at 0.1 rad for 5 s (stuck at an offset);
* ``pinned pi/2 5s``: the reading held at exactly +π/2 for 5 s (a sensor at its rail).

Re-acquired: from that sample on, the torque command stays within 1 % of τmax (8 N·m) of the
fault-free run's; the number printed is the samples (Ts = 0.1 s) after the fault ends. ``held``
counts the samples at ±τmax (within 1e-9) during and after the fault that the fault-free run does
not have. tests/test_recovery.py asserts a subset of this table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import BUILTIN_TABLES, Scenario, scenario_from_mapping

CONTROLLERS = ("pid", "pid_ff", "mpc_unconstrained", "mpc_constrained")
FAULT_AT = 12.0  # s
DURATION = 200.0  # s: a 60 s outage from 12 s and the PID's slow re-acquisition after it
FAULTS: dict[str, tuple[dict[str, object], float]] = {
    "nan 1s": ({"nan_bursts": {"times_s": [FAULT_AT], "durations_s": [1.0]}}, 1.0),
    "nan 10s": ({"nan_bursts": {"times_s": [FAULT_AT], "durations_s": [10.0]}}, 10.0),
    "nan 30s": ({"nan_bursts": {"times_s": [FAULT_AT], "durations_s": [30.0]}}, 30.0),
    "nan 60s": ({"nan_bursts": {"times_s": [FAULT_AT], "durations_s": [60.0]}}, 60.0),
    "stuck 5s": ({"stuck": {"times_s": [FAULT_AT], "durations_s": [5.0]}}, 5.0),
    "stuck 0.1 rad 5s": ({"stuck": {"times_s": [FAULT_AT], "durations_s": [5.0], "values_rad": [0.1]}}, 5.0),
    "pinned pi/2 5s": ({"stuck": {"times_s": [FAULT_AT], "durations_s": [5.0], "values_rad": [math.pi / 2]}}, 5.0),
}
"""Fault kind → (the ``[scenarios.NAME.sensor]`` table, fault length in s)."""


def _scenario(sensor: dict[str, object] | None) -> Scenario:
    table: dict[str, object] = {**BUILTIN_TABLES["step_15lb"], "duration_s": DURATION}
    if sensor is not None:
        table["sensor"] = sensor
    return scenario_from_mapping("recovery", table)


def run(name: str, sensor: dict[str, object] | None, settings: Settings | None = None) -> SimResult:
    """One closed-loop run of controller ``name`` with the fault ``sensor`` (None: fault-free)."""
    s = settings or Settings()
    s = dataclasses.replace(s, mpc=dataclasses.replace(s.mpc, qp_backend="daqp"))
    ctrl = build_controllers(RollModel(), s, [name])[name]
    return simulate(ctrl, make_plant(RollModel(), s, ctrl.Ts), _scenario(sensor), s)


def reacquisition(faulty: SimResult, clean: SimResult, t_back: float, tol: float) -> int | None:
    """Samples after ``t_back`` until |τ_faulty − τ_clean| <= tol for good; None: not within the run."""
    k0 = round(t_back / faulty.Ts)
    late = np.flatnonzero(np.abs(faulty.tau_cmd - clean.tau_cmd)[k0:] > tol)
    if late.size == 0:
        return 0
    if k0 + int(late[-1]) + 1 >= faulty.tau_cmd.size:
        return None
    return int(late[-1]) + 1


def held_at_limit(faulty: SimResult, clean: SimResult) -> int:
    """Samples at ±τmax in the faulty run (from the fault on) that are not at ±τmax in the clean run."""
    k0 = round(FAULT_AT / faulty.Ts)
    lim = faulty.tau_max * (1.0 - 1e-9)
    at = np.abs(faulty.tau_cmd[k0:]) >= lim
    clean_at = np.abs(clean.tau_cmd[k0:]) >= lim
    return int(np.sum(at & ~clean_at))


def table(controllers: Sequence[str] = CONTROLLERS, faults: Sequence[str] = tuple(FAULTS)) -> list[dict[str, object]]:
    """Rows ``{controller, fault, reacq, held, rejected, failures}`` (reacq None: not within the run)."""
    rows: list[dict[str, object]] = []
    for name in controllers:
        clean = run(name, None)
        tol = 0.01 * clean.tau_max
        for fault in faults:
            sensor, length = FAULTS[fault]
            r = run(name, sensor)
            rows.append(
                {
                    "controller": name,
                    "fault": fault,
                    "reacq": reacquisition(r, clean, FAULT_AT + length, tol),
                    "held": held_at_limit(r, clean),
                    "rejected": r.rejected_samples,
                    "failures": r.sensor_failures,
                }
            )
    return rows


def main() -> None:
    """Print the table."""
    rows = table()
    print(f"{'controller':<18} {'fault':<18} {'reacq':>7} {'held':>5} {'rejected':>9} {'failures':>9}")
    for r in rows:
        reacq = "never" if r["reacq"] is None else str(r["reacq"])
        print(
            f"{r['controller']!s:<18} {r['fault']!s:<18} {reacq:>7} {r['held']!s:>5} "
            f"{r['rejected']!s:>9} {r['failures']!s:>9}"
        )
    print(
        f"reacq: samples (Ts = 0.1 s) after the fault ends until the torque stays within 1 % of τmax of the "
        f"fault-free run ({DURATION:g} s step_15lb, fault from {FAULT_AT:g} s); never = not within the run; "
        "held: extra samples at ±τmax"
    )


if __name__ == "__main__":
    main()
