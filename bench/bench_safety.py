"""Sensor faults in closed loop: re-acquisition after a NaN burst and the excursion a spike costs.

Run: ``.venv/bin/python bench/bench_safety.py`` (or ``make bench``). For every controller
(PID, unconstrained MPC, constrained MPC with the DAQP and the cvxpy QP path) on ``step_15lb``
(nominal wing, default settings and noise, the same noise sequence in every run):

* re-acquisition: after a 1 s NaN burst (from t = 12 s, in the transient, and from t = 25 s, at
  rest), the number of samples after good readings return until the torque command stays
  within 1 % of τmax (8 N·m) of the fault-free run's command for the rest of the run;
* spike: the largest wingtip difference a 1e30 rad reading at t = 20 s causes (run with the NaN
  burst and the spike against the run with the burst only), and the rejected-sample counter.
docs/safety.md states the bounds these numbers support (tested in tests/test_safety_faults.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cwstab.config import Settings
from cwstab.controllers.factory import build_controllers
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import BUILTIN_TABLES, Scenario, all_scenarios, scenario_from_mapping

RUNS = [
    ("pid", "daqp"),
    ("pid_ff", "daqp"),
    ("mpc_unconstrained", "daqp"),
    ("mpc_constrained", "daqp"),
    ("mpc_constrained", "cvxpy"),
]


def _burst(t0: float) -> Scenario:
    table = {**BUILTIN_TABLES["step_15lb"], "sensor": {"nan_bursts": {"times_s": [t0], "durations_s": [1.0]}}}
    return scenario_from_mapping(f"nan_{t0:g}", table)


def _run(name: str, backend: str, sc: Scenario) -> SimResult:
    s = Settings()
    s = dataclasses.replace(s, mpc=dataclasses.replace(s.mpc, qp_backend=backend))
    ctrl = build_controllers(RollModel(), s, [name])[name]
    return simulate(ctrl, make_plant(RollModel(), s, ctrl.Ts), sc, s)


def reacquisition_samples(faulty: SimResult, clean: SimResult, t_back: float, tol: float) -> int:
    """Samples after ``t_back`` until |τ_faulty − τ_clean| <= tol for good."""
    k0 = round(t_back / faulty.Ts)
    late = np.flatnonzero(np.abs(faulty.tau_cmd - clean.tau_cmd)[k0:] > tol)
    return 0 if late.size == 0 else int(late[-1]) + 1


def main() -> None:
    """Print the table."""
    scen = all_scenarios(Settings())
    print(f"{'controller':<28} {'reacq@13s':>10} {'reacq@26s':>10} {'spike tip mm':>13} {'rejected':>9}")
    for name, backend in RUNS:
        clean = _run(name, backend, scen["step_15lb"])
        b12, b25 = _run(name, backend, _burst(12.0)), _run(name, backend, _burst(25.0))
        both = _run(name, backend, scen["step_15lb_faults"])
        tol = 0.01 * clean.tau_max
        r12 = reacquisition_samples(b12, clean, 13.0, tol)
        r25 = reacquisition_samples(b25, clean, 26.0, tol)
        spike = float(np.abs(both.tip - b12.tip)[both.t >= 20.0].max())
        label = f"{name} ({backend})" if name == "mpc_constrained" else name
        print(f"{label:<28} {r12:>10} {r25:>10} {1e3 * spike:>13.3f} {both.rejected_samples:>9}")
    print("reacq: samples (Ts = 0.1 s) until the torque stays within 1 % of τmax of the fault-free run")


if __name__ == "__main__":
    main()
