"""The exported C keeps the sensor-fault contract of docs/safety.md, like the Python controllers.

* Closed loop ``step_15lb`` with a 1 s NaN burst at t = 12 s and a 1e30 rad spike at t = 20 s,
  both C variants in float32 and double (the Python controllers on the same faults are the
  reference): the run settles, the torque is finite and within ±τmax, the wingtip excursion the
  spike causes is below 1 cm, and the C commands equal the Python ones (fed the same faulty
  readings) to the equivalence tolerance of tests/test_c_equivalence.py; the counters agree.
* Any bits as the reading (NaN payloads, ±inf, 1e30, 1e35 — beyond float32's useful range —,
  random bit patterns): the command stays finite and within ±τmax, and the controller still
  regulates when good readings return.
* ``cwstab_init`` twice without ``cwstab_free``, under ASan's leak checker: no leak (there is
  no heap at all).
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects

from cwstab.config import ObserverSettings, Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import compile_harness, compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios
from cwstab.verify.ctypes_controller import CompiledController

TOL = {False: 1e-3, True: 1e-9}  # × τmax, float32 / double (as tests/test_c_equivalence.py)
HARNESS = Path(__file__).with_name("c_harness.c")
NAN_BURST = (12.0, 13.0)  # s, readings NaN on [start, end)
SPIKE_AT = 20.0  # s, one reading of 1e30 rad

pytestmark = [pytest.mark.slow, pytest.mark.c]  # compiles and runs C (> 5 s)


class FaultyChannel:
    """A controller behind a faulty roll sensor: NaN on the burst, a 1e30 spike; records what it passed on."""

    def __init__(self, inner: object, *, nan_burst: bool = True, spike: bool = True) -> None:
        self.inner = inner
        self.name: str = inner.name  # type: ignore[attr-defined]
        self.Ts: float = inner.Ts  # type: ignore[attr-defined]
        self.nan_burst, self.spike = nan_burst, spike
        self.sent: list[float] = []

    def reset(self) -> None:
        self.inner.reset()  # type: ignore[attr-defined]
        self.sent = []

    def step(self, y: float) -> float:
        t = len(self.sent) * self.Ts
        if self.nan_burst and NAN_BURST[0] - 1e-9 <= t < NAN_BURST[1] - 1e-9:
            y = math.nan
        if self.spike and abs(t - SPIKE_AT) < 1e-9:
            y = 1e30
        self.sent.append(y)
        return float(self.inner.step(y))  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


RAMP = ObserverSettings(disturbance="ramp", poles=(0.7, 0.75, 0.8, 0.85), rate_tau_s=2.0)
"""The ramp wind model (4 observer states) of the fault runs, as in tests/test_c_equivalence.py."""


@pytest.fixture(scope="module")
def design() -> EstimationMPCDesign:
    return design_estimation_mpc(RollModel.nominal(), Settings())


@pytest.fixture(scope="module")
def ramp_design() -> EstimationMPCDesign:
    return design_estimation_mpc(RollModel.nominal(), replace(Settings(), observer=RAMP))


def _compile(
    factory: pytest.TempPathFactory, design: EstimationMPCDesign, daqp_src: Path, objects: DaqpObjects, tag: str
) -> dict[tuple[bool, bool], Path]:
    out = {}
    for double in (False, True):
        d = factory.mktemp(f"{tag}-{'double' if double else 'float'}")
        (d / HEADER_NAME).write_text(render_gains_header(design, "test-digest", double=double))
        write_controller_sources(d, double=double)
        for con in (False, True):
            with objects.lock() as cache:
                out[(con, double)] = compile_shared(d, daqp_src, double=double, constrained=con, daqp_cache=cache)
    return out


@pytest.fixture(scope="module")
def libs(
    tmp_path_factory: pytest.TempPathFactory, design: EstimationMPCDesign, daqp_src: Path, daqp_objects: DaqpObjects
) -> dict[tuple[bool, bool], Path]:
    return _compile(tmp_path_factory, design, daqp_src, daqp_objects, "fault")


@pytest.fixture(scope="module")
def ramp_libs(
    tmp_path_factory: pytest.TempPathFactory,
    ramp_design: EstimationMPCDesign,
    daqp_src: Path,
    daqp_objects: DaqpObjects,
) -> dict[tuple[bool, bool], Path]:
    return _compile(tmp_path_factory, ramp_design, daqp_src, daqp_objects, "ramp")


def _case(request: pytest.FixtureRequest, wind: str) -> tuple[dict[tuple[bool, bool], Path], EstimationMPCDesign]:
    """The libraries and the design of the constant or the ramp wind model."""
    if wind == "ramp":
        return request.getfixturevalue("ramp_libs"), request.getfixturevalue("ramp_design")
    return request.getfixturevalue("libs"), request.getfixturevalue("design")


def _scenario() -> tuple[Settings, object]:
    s = Settings()
    (sc,) = [x for x in select_scenarios(s) if x.name == "step_15lb"]
    return s, sc


def _run(ctrl: object, design: EstimationMPCDesign, **faults: bool) -> tuple[SimResult, list[float]]:
    s, sc = _scenario()
    ch = FaultyChannel(ctrl, **faults)
    r = simulate(ch, make_plant(design.model, s, design.Ts), sc, s)  # type: ignore[arg-type]
    return r, ch.sent


def _check_fault_run(r: SimResult, r_nospike: SimResult, tau_max: float, what: str) -> float:
    assert np.all(np.isfinite(r.tau_cmd)), what
    assert np.max(np.abs(r.tau_cmd)) <= tau_max, what
    m = compute_metrics(r)
    assert math.isfinite(m.settling_time_s), f"{what}: did not settle"
    after = r.t >= SPIKE_AT - 1e-9
    excursion = float(np.max(np.abs(r.tip[after] - r_nospike.tip[after])))
    assert excursion < 0.01, f"{what}: spike excursion {excursion:.4f} m"
    return excursion


@pytest.mark.parametrize("wind", ["constant", "ramp"])
@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_fault_scenario_c_and_python(
    request: pytest.FixtureRequest, constrained: bool, double: bool, wind: str
) -> None:
    libs, design = _case(request, wind)

    def py() -> EstimationMPC:
        return EstimationMPC(design, DaqpQP(design.qp) if constrained else None)

    tau_max = design.tau_max
    r_py, sent = _run(py(), design)
    r_py0, _ = _run(py(), design, spike=False)
    exc_py = _check_fault_run(r_py, r_py0, tau_max, "python")
    n_bad = sum(1 for y in sent if not (math.isfinite(y) and abs(y) < 1.0))
    assert n_bad == 11  # ten NaN readings and one spike reached the controller
    c = CompiledController(libs[(constrained, double)], design)
    try:
        # open loop on Python's faulty readings: the same commands, the same counters
        c.reset()
        tau_c = np.array([c.step(y) for y in sent])
        err = float(np.max(np.abs(tau_c - r_py.tau_cmd)))
        assert err < TOL[double] * tau_max, f"max |tau_C - tau_Py| = {err / tau_max:.2e} tau_max"
        assert c.rejected_samples == r_py_rejected(r_py, sent, design) >= 11
        assert c.qp_fallbacks == 0  # the gate keeps the QP's data finite
        # closed loop of the compiled controller itself
        r_c, _ = _run(c, design)
        r_c0, _ = _run(c, design, spike=False)
        exc_c = _check_fault_run(r_c, r_c0, tau_max, "C")
    finally:
        c.close()
    print(f"\nspike excursion: python {exc_py * 1e3:.3f} mm, C {exc_c * 1e3:.3f} mm; max |dtau| {err:.2e} N*m")


def r_py_rejected(r: SimResult, sent: list[float], design: EstimationMPCDesign) -> int:
    """The Python controller's rejection count for the readings ``sent`` (re-run open loop)."""
    ctrl = EstimationMPC(design)
    for y in sent:
        ctrl.step(y)
    return ctrl.rejected_samples


def _special_bits(double: bool) -> list[int]:
    if double:
        f = [math.nan, math.inf, -math.inf, 1e30, -1e30, 1e35, 1e300, -1e308, 5e-324]
        bits = [struct.unpack("<Q", struct.pack("<d", v))[0] for v in f]
        return [*bits, 0x7FF0000000000001, 0xFFF8DEADBEEF0000, 0x7FFFFFFFFFFFFFFF]
    f = [math.nan, math.inf, -math.inf, 1e30, -1e30, 1e35, -1e35, 3.4e38, 1e-45]
    bits = [struct.unpack("<I", struct.pack("<f", v))[0] for v in f]
    return [*bits, 0x7F800001, 0xFFC0FFEE, 0x7FFFFFFF, 0xFF800000]


@pytest.mark.parametrize("wind", ["constant", "ramp"])
@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_any_bits_give_a_bounded_command(
    request: pytest.FixtureRequest, constrained: bool, double: bool, wind: str
) -> None:
    libs, design = _case(request, wind)
    rng = np.random.default_rng(7)
    width = 64 if double else 32
    tau_max = design.tau_max
    c = CompiledController(libs[(constrained, double)], design)
    try:
        c.reset()
        out = []
        for _ in range(20):  # a regulated start, a fault, good readings again
            for b in _special_bits(double):
                out.append(c.step_bits(b))
            for b in rng.integers(0, 2**width - 1, size=300, dtype=np.uint64, endpoint=True):
                out.append(c.step_bits(int(b)))
            for _ in range(50):  # noisy: a constant reading is a frozen sensor to the default stale rule
                out.append(c.step(0.01 + 1e-4 * float(rng.standard_normal())))
        out_arr = np.array(out)
        assert np.all(np.isfinite(out_arr))
        assert np.max(np.abs(out_arr)) <= tau_max
        assert c.rejected_samples > 20 * 100  # about half the random patterns are small finite numbers
        # good readings again: the controller re-acquires and regulates (pushes back against +10 mrad)
        tail = [c.step(0.01 + 1e-4 * float(rng.standard_normal())) for _ in range(200)]
        assert np.all(np.isfinite(tail))
        assert tail[-1] < 0.0
    finally:
        c.close()


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_init_twice_does_not_leak(
    libs: dict[tuple[bool, bool], Path], daqp_src: Path, daqp_objects: DaqpObjects, double: bool
) -> None:
    """ASan/LSan build: ``cwstab_init`` twice without ``cwstab_free``, then faulty readings; no leak, no UB."""
    out = libs[(True, double)].parent
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1", "UBSAN_OPTIONS": "halt_on_error=1"}
    for constrained in (False, True):
        with daqp_objects.lock() as cache:
            exe = compile_harness(
                out, daqp_src, HARNESS, double=double, constrained=constrained, sanitize=True, daqp_cache=cache
            )
        good = [f"{0.01 + 1e-4 * i:.4f}" for i in range(20)]  # distinct: not a frozen sensor (stale rule)
        after = [f"{0.0125 - 1e-4 * i:.4f}" for i in range(20)]  # fresh after the fault
        text = "\n".join([*good, "nan", "inf", "-inf", "1e30", "1e35", *after]) + "\n"
        p = subprocess.run(
            [str(exe), "--init-twice"], input=text, capture_output=True, text=True, env=env, timeout=120, check=False
        )
        assert p.returncode == 0, p.stderr[-2000:]
        assert "LeakSanitizer" not in p.stderr
        assert "runtime error" not in p.stderr
        lines = p.stdout.split("\n")
        taus = [float(v) for v in lines[:45]]
        assert all(math.isfinite(v) for v in taus)
        assert lines[45] == "fallbacks 0"
        assert lines[46] == "rejected 5"


def test_faults_change_nothing_when_absent(libs: dict[tuple[bool, bool], Path], design: EstimationMPCDesign) -> None:
    """A fault-free run rejects nothing (the default gate passes the built-in scenarios' readings)."""
    s, sc = _scenario()
    s = replace(s, noise=replace(s.noise, seed=3))
    c = CompiledController(libs[(False, True)], design)
    try:
        r = simulate(c, make_plant(design.model, s, design.Ts), sc, s)  # type: ignore[arg-type]
        assert c.rejected_samples == 0
        assert c.sensor_failures == 0
        assert math.isfinite(compute_metrics(r).settling_time_s)
    finally:
        c.close()


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_frozen_offset_and_pinned_readings_c_equals_python(
    libs: dict[tuple[bool, bool], Path], design: EstimationMPCDesign, constrained: bool, double: bool
) -> None:
    """Stale detection (default: 7 repeats) and the fresh-reading rule of the re-opened gate, C = Python."""
    assert design.gate.stale == 7
    rng = np.random.default_rng(5)

    def noisy(n: int) -> list[float]:
        v = rng.normal(0.0, 0.002, n)
        return [float(np.float32(x)) if not double else float(x) for x in v]

    frozen = noisy(1) * 50
    ys = noisy(30) + frozen + noisy(30) + [0.1] * 50 + noisy(30) + [math.pi / 2] * 50 + noisy(60)
    py = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
    c = CompiledController(libs[(constrained, double)], design)
    try:
        c.reset()
        for k, y in enumerate(ys):
            t_py, t_c = py.step(y), c.step(y)
            assert abs(t_py - t_c) < TOL[double] * design.tau_max, (k, t_py, t_c)
            assert py.rejected_samples == c.rejected_samples, k
        assert py.sensor_failures == c.sensor_failures == 3  # each 5 s fault is a declared failure
        assert py.rejected_samples == 43 + 50 + 50  # frozen: 7 repeats accepted; offset, pinned: none
    finally:
        c.close()
