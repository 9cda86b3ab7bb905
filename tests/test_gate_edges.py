"""The sensor gate at its edges: Python and the exported C accept the same readings, bit for bit (issue 19).

Readings across ±π/2 ± a few ulps (in the precision of the build: float32 values for the float
header, doubles for --double), NaN payloads, ±0, subnormals and ±inf. Each is fed between noisy good
readings to the Python controller (the reading as a double) and to the compiled C (the same bits);
the rejection counters must agree reading by reading and the commands within 1e-3·τmax — on the host
(float and double) and on the Cortex-M4F PIL image in QEMU (float32, ``pil``). Before the
fix the float C accepted float32(π/2) > π/2, which Python rejects (1.39·τmax apart).
"""

from __future__ import annotations

import math
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects

from cwstab.config import SafetySettings, Settings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.export.c_build import compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, gate_bound_literal, render_gains_header
from cwstab.model import RollModel
from cwstab.safety import GateParams, SensorGate
from cwstab.verify.ctypes_controller import CompiledController

pytestmark = [pytest.mark.c, pytest.mark.slow]

HALF_PI = math.pi / 2


def _f32(v: float) -> float:
    return float(np.float32(v))


def _edge_readings(double: bool) -> list[tuple[float, int]]:
    """(value as a double, IEEE bits in the build's precision) of every edge reading."""
    out: list[tuple[float, int]] = []
    if double:
        base = [HALF_PI, -HALF_PI]
        vals = []
        for b in base:
            x = b
            for _ in range(4):
                x = float(np.nextafter(x, math.inf))
            for _ in range(9):
                vals.append(x)
                x = float(np.nextafter(x, -math.inf))
        vals += [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, math.inf, -math.inf]
        out = [(v, struct.unpack("<Q", struct.pack("<d", v))[0]) for v in vals]
        nans = [0x7FF8000000000000, 0x7FF0000000000001, 0xFFF8DEADBEEF0000, 0x7FFFFFFFFFFFFFFF]
        out += [(math.nan, b) for b in nans]
        return out
    vals32: list[np.float32] = []
    for b in (np.float32(HALF_PI), np.float32(-HALF_PI)):
        x = b
        for _ in range(4):
            x = np.nextafter(x, np.float32(np.inf))
        for _ in range(9):
            vals32.append(x)
            x = np.nextafter(x, np.float32(-np.inf))
    vals32 += [np.float32(v) for v in (0.0, -0.0, 1e-45, -1e-45, 1.1754944e-38, np.inf, -np.inf)]
    out = [(float(v), struct.unpack("<I", struct.pack("<f", float(v)))[0]) for v in vals32]
    out += [(math.nan, b) for b in (0x7FC00000, 0x7F800001, 0xFFC0FFEE, 0x7FFFFFFF)]
    return out


@pytest.fixture(scope="module")
def design() -> EstimationMPCDesign:
    # innovation gate and stale detection off: the bound and finiteness alone decide
    s = Settings()
    s = replace(s, safety=SafetySettings(innovation_gate_sigma=0.0, stale_samples=0))
    return design_estimation_mpc(RollModel.nominal(), s)


@pytest.fixture(scope="module")
def libs(
    tmp_path_factory: pytest.TempPathFactory, design: EstimationMPCDesign, daqp_src: Path, daqp_objects: DaqpObjects
) -> dict[tuple[bool, bool], Path]:
    out = {}
    for double in (False, True):
        d = tmp_path_factory.mktemp(f"edge-{'double' if double else 'float'}")
        (d / HEADER_NAME).write_text(render_gains_header(design, "test-digest", double=double))
        write_controller_sources(d, double=double)
        for con in (False, True):
            with daqp_objects.lock() as cache:
                out[(con, double)] = compile_shared(d, daqp_src, double=double, constrained=con, daqp_cache=cache)
    return out


def test_float_bound_is_rounded_up() -> None:
    b = gate_bound_literal(HALF_PI, double=False)
    assert b >= HALF_PI
    assert b == _f32(b)
    assert float(np.nextafter(np.float32(b), np.float32(0))) < HALF_PI
    assert gate_bound_literal(HALF_PI, double=True) == HALF_PI
    assert gate_bound_literal(0.5, double=False) == 0.5  # a float32 bound stays itself


def test_reading_at_the_bound_is_rejected() -> None:
    g = SensorGate(GateParams(HALF_PI, 0.0, 5, 0, 20, 16.0, 800.0))
    assert not g.accept(HALF_PI, 0.0)
    assert not g.accept(-HALF_PI, 0.0)
    assert g.accept(float(np.nextafter(HALF_PI, 0.0)), 0.0)


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_edge_readings_same_decision_and_command(
    libs: dict[tuple[bool, bool], Path], design: EstimationMPCDesign, constrained: bool, double: bool
) -> None:
    rng = np.random.default_rng(11)
    py = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
    c = CompiledController(libs[(constrained, double)], design)
    tau_max = design.tau_max
    try:
        py.reset()
        c.reset()
        worst = 0.0
        for value, bits in _edge_readings(double):
            good = rng.normal(0.0, 0.002, 4)
            if not double:
                good = good.astype(np.float32).astype(float)
            for y in good:
                worst = max(worst, abs(py.step(float(y)) - c.step(float(y))))
            before_py, before_c = py.rejected_samples, c.rejected_samples
            t_py, t_c = py.step(value), c.step_bits(bits)
            assert py.rejected_samples - before_py == c.rejected_samples - before_c, (value, hex(bits))
            assert math.isfinite(t_c)
            assert abs(t_c) <= tau_max
            worst = max(worst, abs(t_py - t_c))
            assert worst < 1e-3 * tau_max, (value, hex(bits), t_py, t_c)
        assert py.rejected_samples == c.rejected_samples > 0
        assert py.sensor_failures == c.sensor_failures
    finally:
        c.close()


@pytest.mark.pil
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
def test_edge_readings_on_the_target(
    tmp_path: Path, design: EstimationMPCDesign, daqp_src: Path, constrained: bool
) -> None:
    """The same sweep on the Cortex-M4F in QEMU (float32, the PIL image): same decisions as Python."""
    import shutil

    from cwstab.verify.pil import QEMU, PilController, StepRecord, build_pil_image, export_design

    if shutil.which(QEMU) is None or shutil.which("arm-none-eabi-gcc") is None:
        pytest.fail(f"{QEMU} or arm-none-eabi-gcc not found (mk/pil.mk installs them)")
    elf = build_pil_image(export_design(design, tmp_path / "export"), daqp_src, constrained=constrained)
    target = PilController(elf, design.Ts, "edge")

    def step_bits(bits: int) -> float:  # the reading's exact bits (struct.pack("<f", nan) would canonicalise)
        assert target._proc is not None
        assert target._proc.stdin is not None
        target._proc.stdin.write(struct.pack("<I", bits))
        target._proc.stdin.flush()
        tau, _ticks, _it, _fb, rej, fail, _caps, _stack = struct.unpack("<f7I", target._read(32))
        target.records.append(StepRecord(float(tau), 0, 0, 0, rej, fail, 0, 0))
        return float(tau)

    rng = np.random.default_rng(11)
    py = EstimationMPC(design, DaqpQP(design.qp) if constrained else None)
    try:
        target.reset()
        py.reset()
        first = target.step(0.0)
        assert abs(first - py.step(0.0)) < 1e-3 * design.tau_max
        for value, bits in _edge_readings(double=False):
            for y in rng.normal(0.0, 0.002, 4).astype(np.float32).astype(float):
                assert abs(target.step(float(y)) - py.step(float(y))) < 1e-3 * design.tau_max
            before = py.rejected_samples
            t_c = step_bits(bits)
            t_py = py.step(value)
            new_c = target.records[-1].rejected - target.records[-2].rejected
            assert new_c == py.rejected_samples - before, (value, hex(bits))
            assert abs(t_c - t_py) < 1e-3 * design.tau_max, (value, hex(bits), t_py, t_c)
        assert target.rejected_samples == py.rejected_samples > 0
    finally:
        target.close()
