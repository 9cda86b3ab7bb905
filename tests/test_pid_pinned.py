"""The one implementation of the PID, ``pid_ff`` and the sensor gate against numbers pinned before it existed.

``tests/reference/pid_gate_golden.npz`` holds the commands and decisions of the scalar ``PID``,
``PIDFeedForward`` and ``SensorGate`` of commit aa1b58d (written twice then: a scalar law and a batched one)
on fixed faulty readings (tests/reference/pid_gate_snapshot.py says how it was made). Both forms of today's
one implementation — on floats (a single run) and on N rows (the batched engine) — must give them: the PID and
the gate bit for bit, ``pid_ff`` to 1e-12 of τmax (its observer's batched update sums in another order).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType

import numpy as np
from module_helpers import load_module

from cwstab.controllers.batch_gate import BatchGate
from cwstab.controllers.pid import BatchPID
from cwstab.model import RollModel
from cwstab.simulate.batch import make_batch_controller

REFERENCE = Path(__file__).parent / "reference"
TAU_MAX = 800.0


def _snapshot() -> ModuleType:
    return load_module(REFERENCE / "pid_gate_snapshot.py")


def _golden() -> dict[str, np.ndarray]:
    with np.load(REFERENCE / "pid_gate_golden.npz") as z:
        return {k: z[k] for k in z.files}


def test_single_runs_give_the_pinned_numbers() -> None:
    snap, gold = _snapshot(), _golden()
    with np.errstate(invalid="ignore", over="ignore"):
        got = snap.single_run_outputs(gold["y"])
    assert np.array_equal(got["pid"], gold["pid"])
    np.testing.assert_allclose(got["pid_ff"], gold["pid_ff"], rtol=1e-12, atol=1e-12 * TAU_MAX)
    assert np.array_equal(got["gate_ok"], gold["gate_ok"])
    assert np.array_equal(got["gate_tau"], gold["gate_tau"])
    assert np.array_equal(got["counts"], gold["counts"])
    assert gold["counts"][:, [1, 3, 5]].min() >= 1  # every row declared a failure: the ramp and the bridge ran


def test_batched_rows_give_the_pinned_numbers() -> None:
    snap, gold = _snapshot(), _golden()
    y = gold["y"]
    n = y.shape[1]
    pid = BatchPID(snap.PID_SETTINGS, TAU_MAX, snap.PID_GATE, n)
    ff = make_batch_controller("pid_ff", RollModel.nominal(), snap.pid_ff_settings(), n)
    gate = BatchGate(snap.BARE_GATE, n)
    ff.reset()
    got_pid, got_ff, got_ok, got_tau = (np.zeros_like(y) for _ in range(4))
    with np.errstate(invalid="ignore", over="ignore"):
        for k in range(y.shape[0]):
            got_pid[k] = pid.step(y[k])
            got_ff[k] = ff.step(y[k])
            got_ok[k] = gate.accept(y[k], np.zeros(n) if k == 0 else 0.9 * y[k - 1])
            got_tau[k] = gate.guard(np.full(n, 700.0 * math.cos(0.3 * k) if k % 3 else math.nan))
    assert np.array_equal(got_pid, gold["pid"])
    np.testing.assert_allclose(got_ff, gold["pid_ff"], rtol=1e-12, atol=1e-12 * TAU_MAX)
    assert np.array_equal(got_ok.astype(bool), gold["gate_ok"])
    assert np.array_equal(got_tau, gold["gate_tau"])
    counts = np.stack([pid.rejected, pid.failures, ff.rejected, ff.failures, gate.rejected, gate.failures], axis=1)
    assert np.array_equal(counts, gold["counts"])
