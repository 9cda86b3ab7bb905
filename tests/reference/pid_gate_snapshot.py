"""Pinned outputs of the PID, ``pid_ff`` and the sensor gate on fixed faulty readings (tests/test_pid_pinned.py).

The readings (stored in the golden) are three rows of 300 samples: a small oscillation with noise, NaN, +inf,
−1e30, innovation outliers, a 45-sample outage (a declared failure) and a stuck run. On them, with the gains
and gate numbers pinned here (the defaults of commit aa1b58d, so a change of the defaults does not move the
golden): the PID's commands (its own gate: NaN bursts, stale repeats, innovation outliers, the gap bridge),
``pid_ff``'s (default settings, nominal wing: the observer's gate decides, the integral restarts after the
failure) and a bare gate's decisions and guarded commands (non-finite commands, the failure ramp).

``python tests/reference/pid_gate_snapshot.py PATH``  writes the golden to PATH with the cwstab it imports.

The committed ``tests/reference/pid_gate_golden.npz`` was written by main at aa1b58d — the scalar
``PID`` / ``PIDFeedForward`` / ``SensorGate``, before they became the one element-wise implementation::

    mkdir /tmp/before && git archive aa1b58d cwstab | tar -x -C /tmp/before
    cd /tmp && PYTHONPATH=/tmp/before python -P REPO/tests/reference/pid_gate_snapshot.py \
        REPO/tests/reference/pid_gate_golden.npz

(``-P``: the working directory must not put another ``cwstab/`` ahead of ``PYTHONPATH``.)
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from cwstab.config import PIDSettings, SafetySettings, Settings
from cwstab.controllers.factory import build_controllers
from cwstab.model import RollModel
from cwstab.safety import GateParams, SensorGate

ROWS, SAMPLES = 3, 300
PID_SETTINGS = PIDSettings(Ts=0.1, Kp=3200.0, Ki=1200.0, Kd=700.0, filter_tau_s=0.2)
PID_GATE = GateParams(math.pi / 2, gate=0.2, reacquire=5, stale=4, fail_samples=20, ramp_step=16.0, tau_max=800.0)
BARE_GATE = GateParams(1.0, gate=0.05, reacquire=3, stale=2, fail_samples=4, ramp_step=50.0, tau_max=800.0)


def readings(seed: int = 7) -> np.ndarray:
    """(SAMPLES, ROWS) plausible readings, rad, with every kind of fault mixed in."""
    rng = np.random.default_rng(seed)
    k = np.arange(SAMPLES)[:, None]
    y = 0.01 * np.sin(k * 0.07 + rng.uniform(0, 6, ROWS)) + 1e-3 * rng.standard_normal((SAMPLES, ROWS))
    bad = rng.random((SAMPLES, ROWS))
    y[bad < 0.03] = np.nan
    y[(bad >= 0.03) & (bad < 0.04)] = np.inf
    y[(bad >= 0.04) & (bad < 0.05)] = -1e30
    y[(bad >= 0.05) & (bad < 0.08)] += 0.3  # innovation outliers
    for r in range(ROWS):  # a long outage (declared failure, ramp) and a stuck sensor
        a = int(rng.integers(20, 150))
        y[a : a + 45, r] = np.nan
        b = int(rng.integers(160, 240))
        y[b : b + 8, r] = y[b, r]
    return y


def pid_ff_settings() -> Settings:
    """The defaults with stale detection at 4 repeats (so ``pid_ff``'s gate rejects the stuck run)."""
    return dataclasses.replace(Settings(), safety=SafetySettings(stale_samples=4))


def single_run_outputs(y: np.ndarray) -> dict[str, np.ndarray]:
    """The single-run objects' outputs on ``y``: ``pid``, ``pid_ff`` commands (N·m), the bare gate's."""
    from cwstab.controllers.pid import PID

    out = {"pid": np.zeros_like(y), "pid_ff": np.zeros_like(y), "gate_ok": np.zeros(y.shape, bool)}
    out["gate_tau"] = np.zeros_like(y)
    counts = []
    for r in range(ROWS):
        pid = PID(PID_SETTINGS, 800.0, PID_GATE)
        ff = build_controllers(RollModel.nominal(), pid_ff_settings(), ["pid_ff"])["pid_ff"]
        gate = SensorGate(BARE_GATE)
        for k in range(SAMPLES):
            out["pid"][k, r] = pid.step(float(y[k, r]))
            out["pid_ff"][k, r] = ff.step(float(y[k, r]))
            pred = 0.0 if k == 0 else 0.9 * float(y[k - 1, r])
            out["gate_ok"][k, r] = gate.accept(float(y[k, r]), pred)
            out["gate_tau"][k, r] = gate.guard(700.0 * math.cos(0.3 * k) if k % 3 else math.nan)
        counts.append([pid.rejected_samples, pid.sensor_failures, ff.rejected_samples, ff.sensor_failures])
        counts[-1].extend([gate.rejected, gate.failures])
    out["counts"] = np.array(counts)
    return out


def main() -> None:
    """Write the golden to the path given."""
    y = readings()
    with np.errstate(invalid="ignore", over="ignore"):
        out = single_run_outputs(y)
    np.savez_compressed(sys.argv[1], y=y, **out)
    rows = out["counts"].tolist()
    print(f"wrote {sys.argv[1]}: counts (pid rejected, failures, pid_ff's, the gate's) per row {rows}")


if __name__ == "__main__":
    main()
