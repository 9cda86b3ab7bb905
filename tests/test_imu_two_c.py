"""Two IMUs in C (issue 21 item 6): the exported C runs the cross-IMU isolation, equal to Python sample by sample.

Two IMUs, each angle (σ 0.1°) + gyro (the settings of tests/test_imu_two.py), the compiled C (host gcc, strict
warnings, ctypes) in closed loop against the same plant, scenarios and seeded sensors as the Python controller:
the fault-free two-IMU run and the four fault scenarios (imu1 stuck, NaN, drifting, a gyro bias step) give the
same commands to 1e-9 τmax (double) and 1e-3 τmax (float32), the same isolated IMU at every control sample and
the same isolation, recovery, rejection and failure counts. Garbage (NaN, ±inf, 1e30, stuck values, random
bits) on either IMU never gives a non-finite or out-of-range command, and the C decides on it as Python does.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects
from imu_helpers import as_received, both_imus_lost, corrupt

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.estimators.imu.c import C_FILES
from cwstab.export.c_build import CController, compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.metrics import compute_metrics
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import SimResult, make_plant, simulate
from cwstab.simulate.scenarios import known_scenarios, scenario_from_mapping
from cwstab.verify.ctypes_controller import CompiledController

pytestmark = [pytest.mark.slow, pytest.mark.c]  # C builds and closed-loop runs (still part of make test)

SIGMA = math.radians(0.1)
EVERY = 15
"""Garbage blocks: one event (a special value, stuck, random bits) per this many samples on average."""
GYRO = {10.0: 0.0099, 100.0: 0.0313}  # °/s per sample (tests/test_imu_two.py)
TOL = {False: 1e-3, True: 1e-9}  # × τmax, float32 / double
FAULTS = ("step_15lb_imu1_stuck", "step_15lb_imu1_nan", "step_15lb_imu1_drift", "step_15lb_gyro1_bias")
CROP_S = {
    "step_15lb": 14.0,
    "step_15lb_imu1_stuck": 24.0,
    "step_15lb_imu1_nan": 16.0,
    "step_15lb_imu1_drift": 14.0,
    "step_15lb_gyro1_bias": 14.0,
}
"""At 100 Hz each run is cut where its decisions are over (the faults start at 11 s; the stuck IMU is re-admitted
at ≈ 23 s, the NaN one at ≈ 15 s; the drift and the bias step are isolated by 13 s): 82 s of the 135 s of the
whole 27 s runs. At 10 Hz the runs are the whole 27 s of tests/test_imu_two.py."""


def two_imus(rate_hz: float) -> Settings:
    """Two IMUs, angle + gyro each, at ``rate_hz`` (the settings of tests/test_imu_two.py)."""
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, 1e3))
    imu = ImuSettings(channels=("angle", "rate"), rate_hz=rate_hz, rate_sigma_deg_s=GYRO[rate_hz])
    return replace(s, observer=obs, sensors=SensorSettings(imu=(imu,) * 2))


BUILDS = {100.0: True, 10.0: False}
"""rate → constrained: the target's build (DAQP) at 100 Hz, the explicit law at 10 Hz."""


@pytest.fixture(scope="module")
def designs() -> dict[float, EstimationMPCDesign]:
    return {r: design_estimation_mpc(RollModel.nominal(), two_imus(r)) for r in BUILDS}


@pytest.fixture(scope="module")
def libs(
    tmp_path_factory: pytest.TempPathFactory,
    designs: dict[float, EstimationMPCDesign],
    daqp_src: Path,
    daqp_objects: DaqpObjects,
) -> dict[tuple[float, bool], Path]:
    """(rate, double) → shared library (strict warnings, -Werror); DAQP from the session's shared build."""
    out: dict[tuple[float, bool], Path] = {}
    for rate, design in designs.items():
        for double in (False, True):
            d = tmp_path_factory.mktemp(f"two{rate:g}-{'double' if double else 'float'}")
            header = render_gains_header(design, "two-imu-test", double=double)
            assert "#define CWSTAB_IMU_ISO 1 " in header
            (d / HEADER_NAME).write_text(header)
            written = {p.name for p in write_controller_sources(d, double=double, design=design)}
            assert set(C_FILES) <= written
            with daqp_objects.lock() as cache:
                out[(rate, double)] = compile_shared(
                    d, daqp_src, double=double, constrained=BUILDS[rate], daqp_cache=cache
                )
    return out


@pytest.mark.parametrize("rate", list(BUILDS), ids=["100Hz-constrained", "10Hz-unconstrained"])
def test_c_isolates_as_python_on_every_fault(
    designs: dict[float, EstimationMPCDesign], libs: dict[tuple[float, bool], Path], rate: float
) -> None:
    """Closed loop, the same seeded sensors: the C's commands and isolation decisions are Python's."""
    design, s = designs[rate], two_imus(rate)
    model = design.model
    known = known_scenarios(s, model)
    ctrls = {dbl: CompiledController(libs[(rate, dbl)], design) for dbl in (False, True)}
    worst = {False: (0.0, ""), True: (0.0, "")}
    counts = {}
    runs: dict[str, SimResult] = {}  # the float32 C's runs
    for name in ("step_15lb", *FAULTS):
        sc = replace(known[name], duration_s=CROP_S[name] if rate == 100.0 else 27.0)
        qp = DaqpQP(design.qp) if BUILDS[rate] else None
        py = simulate(EstimationMPC(design, qp), make_plant(model, s, design.Ts), sc, s)
        assert py.imu_isolated is not None
        counts[name] = (py.imu_isolations, py.imu_recoveries)
        for dbl, ctrl in ctrls.items():
            c = simulate(ctrl, make_plant(model, s, design.Ts), sc, s)
            err = float(np.max(np.abs(c.tau_cmd - py.tau_cmd))) / design.tau_max
            if err > worst[dbl][0]:
                worst[dbl] = (err, name)
            assert c.imu_isolated is not None
            assert np.array_equal(c.imu_isolated, py.imu_isolated), (name, dbl)  # the same IMU, the same samples
            got = (c.imu_isolations, c.imu_recoveries, c.rejected_samples, c.sensor_failures)
            assert got == (py.imu_isolations, py.imu_recoveries, py.rejected_samples, py.sensor_failures), name
            assert c.qp_fallbacks == py.qp_fallbacks == 0
            assert np.all(np.isfinite(c.tau_cmd))
            assert np.all(np.abs(c.tau_cmd) <= design.tau_max)
            if not dbl:
                runs[name] = c
    # the runs exercised what they are for: nothing isolated fault-free, each fault isolated, stuck and NaN re-admitted
    assert counts["step_15lb"] == (0, 0)
    assert all(counts[f][0] == 1 for f in FAULTS)
    assert counts["step_15lb_imu1_stuck"][1] == counts["step_15lb_imu1_nan"][1] == 1
    for dbl, (err, where) in worst.items():
        prec = "double" if dbl else "float32"
        print(f"\ntwo IMUs {rate:g} Hz {prec}: max |tau_C - tau_Py| {err:.3e} tau_max ({where})")
        assert err <= TOL[dbl], (dbl, where)
    if rate == 10.0:  # whole runs: issue 21's checks on the C's own runs (tests/test_imu_two.py's on Python's)
        _check_the_faults(runs, design.tau_max)


def _check_the_faults(runs: dict[str, SimResult], tau_max: float) -> None:
    """Each fault: isolated once (imu1 only; stuck and NaN within 1 s of t = 11 s), settle within 10 % of the
    fault-free run, the command within 5 % τmax of the fault-free run's within 0.5 s of the isolation."""
    free = runs["step_15lb"]
    s_free = compute_metrics(free).settling_time_s
    for name in FAULTS:
        r = runs[name]
        assert r.imu_isolated is not None
        iso = np.flatnonzero(r.imu_isolated != 0)
        assert set(np.unique(r.imu_isolated[iso]).tolist()) == {2}, name  # imu1, never the healthy imu0
        t_iso = float(r.t[int(iso[0])])
        assert t_iso >= 11.0, name
        if name in ("step_15lb_imu1_stuck", "step_15lb_imu1_nan"):
            assert t_iso - 11.0 <= 1.0, (name, t_iso)
        near = (r.t >= t_iso - 0.5) & (r.t <= t_iso + 0.5)
        assert np.abs(r.tau_cmd - free.tau_cmd)[near].max() <= 0.05 * tau_max, name
        assert compute_metrics(r).settling_time_s <= 1.1 * s_free, name


def test_both_imus_lost_is_the_failure_ramp_in_c(
    designs: dict[float, EstimationMPCDesign], libs: dict[tuple[float, bool], Path]
) -> None:
    """Both IMUs NaN for 5 s: one declared failure and the ramp to zero, in C as in Python (no isolation)."""
    design, s = designs[10.0], two_imus(10.0)
    table = both_imus_lost()
    sc = replace(scenario_from_mapping("both_lost", table), duration_s=19.5)
    py = simulate(EstimationMPC(design), make_plant(design.model, s, design.Ts), sc, s)
    assert (py.sensor_failures, py.imu_isolations) == (1, 0)
    for dbl in (False, True):
        c = simulate(CompiledController(libs[(10.0, dbl)], design), make_plant(design.model, s, design.Ts), sc, s)
        assert (c.sensor_failures, c.imu_isolations, c.rejected_samples) == (1, 0, py.rejected_samples), dbl
        assert float(np.max(np.abs(c.tau_cmd - py.tau_cmd))) <= TOL[dbl] * design.tau_max, dbl
        k0 = int(np.searchsorted(c.t, 16.0 - 1e-9))  # the failure is declared after failure_after_s = 2 s
        seg = np.abs(c.tau_cmd[k0 : int(np.searchsorted(c.t, 19.0))])
        assert np.all(np.diff(seg) <= 1e-6 * design.tau_max)  # towards zero
        assert np.all(np.abs(np.diff(seg)) <= design.gate.ramp_step * (1 + 1e-6))


def _garbage_blocks(ratio: int, n: int, seed: int, double: bool) -> np.ndarray:
    """``n`` blocks ``(ratio, 4)`` of two IMUs: a noisy oscillation, runs of NaN, ±inf, 1e30, stuck values and random
    bits on either IMU's channels (now and then on both at once)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n * ratio) * (0.1 / ratio)  # s
    w, gyro = 1.0, math.radians(GYRO[10.0 * ratio])  # rad/s; the design's gyro σ, rad/s
    clean = np.stack([0.01 * np.sin(w * t), 0.01 * w * np.cos(w * t)], axis=1)  # a roll and its rate
    noise = rng.standard_normal((n * ratio, 4)) * np.array([SIGMA, gyro, SIGMA, gyro])
    y = np.concatenate([clean, clean], axis=1) + noise
    for _ in range(n // EVERY):
        a = int(rng.integers(0, n * ratio - 30))
        cols = [int(rng.integers(0, 4))] if rng.random() < 0.8 else [0, 1, 2, 3]
        kind = int(rng.integers(0, 4))
        corrupt(y, a, cols, kind, rng, double=double, special_max=30, stuck_max=40)
    return as_received(y, double).reshape(n, ratio, 4)


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
def test_garbage_on_either_imu_stays_safe_and_agrees(
    designs: dict[float, EstimationMPCDesign], libs: dict[tuple[float, bool], Path], double: bool
) -> None:
    """Open loop on garbage: the C's commands finite, within ±τmax, equal to Python's, the same counts."""
    design = designs[10.0]
    assert design.sensing is not None
    blocks = _garbage_blocks(design.sensing.ratio, 600, seed=21 + double, double=double)
    py = EstimationMPC(design)
    c = CController(libs[(10.0, double)])
    iso = py.estimator.isolation  # type: ignore[attr-defined]
    worst, isolated = 0.0, 0
    for k, b in enumerate(blocks):
        py.sense(b)
        tau_py = py.step(math.nan)  # no RuntimeWarning either on a signalling NaN (the suite makes warnings errors)
        for row in b[-1:] if k == 0 else b:
            c.imu_sample(row.tolist())
        tau_c = c.step(0.0)
        assert math.isfinite(tau_c)
        assert abs(tau_c) <= design.tau_max
        assert np.all(np.isfinite(c.imu_state(design.sensing.aug.n)))
        slots, n_iso, n_back = c.imu_isolation()
        assert (slots, n_iso, n_back) == (iso.mask, iso.isolations, iso.recoveries), k  # IMUs 0, 1 = slots 0, 1
        isolated += slots != 0
        worst = max(worst, abs(tau_c - tau_py))
    assert (c.rejected_samples, c.sensor_failures) == (py.rejected_samples, py.sensor_failures)
    assert c.rejected_samples > 100
    print(f"\ngarbage: {iso.isolations} isolations, {iso.recoveries} recoveries, {isolated} isolated steps")
    assert iso.isolations >= 1  # the cross check was exercised (open loop: no re-admission)
    assert isolated > 0
    assert worst <= TOL[double] * design.tau_max


def test_cwstab_design_exports_the_two_imu_c(tmp_path: Path) -> None:
    """``cwstab design`` writes the family's C with the cross check for two IMUs (no refusal any more)."""
    from cwstab.export.c_header import c_export_refusal
    from cwstab.steps.design import design_step

    s = two_imus(10.0)
    run = design_step(None, None, None, tmp_path / "d", settings=s)
    assert c_export_refusal(run.design) is None
    assert {p.name for p in run.files} >= {*C_FILES, HEADER_NAME}
    header = (tmp_path / "d" / HEADER_NAME).read_text()
    assert "#define CWSTAB_IMU_ISO 1 " in header
    assert "cwstab_imu_pair_thr" in header


def test_two_angle_only_imus_in_c(tmp_path: Path, daqp_src: Path) -> None:
    """Two IMUs with an angle each (one pair, no gyro bias state): the same C, equal to Python, the same isolation."""
    s = two_imus(10.0)
    imu = ImuSettings(channels=("angle",), rate_hz=10.0)
    s = replace(s, sensors=SensorSettings(imu=(imu,) * 2))
    design = design_estimation_mpc(RollModel.nominal(), s)
    assert design.sensing is not None
    assert design.sensing.isolation is not None
    assert design.sensing.aug.n == 3
    (tmp_path / HEADER_NAME).write_text(render_gains_header(design, "two-angle", double=True))
    write_controller_sources(tmp_path, double=True, design=design)
    lib = compile_shared(tmp_path, daqp_src, double=True, constrained=False)
    sc = replace(known_scenarios(s, design.model)["step_15lb_imu1_drift"], duration_s=27.0)  # on the angle
    py = simulate(EstimationMPC(design), make_plant(design.model, s, design.Ts), sc, s)
    c = simulate(CompiledController(lib, design), make_plant(design.model, s, design.Ts), sc, s)
    assert py.imu_isolations == 1
    assert c.imu_isolated is not None
    assert py.imu_isolated is not None
    assert np.array_equal(c.imu_isolated, py.imu_isolated)
    assert (c.imu_isolations, c.imu_recoveries, c.rejected_samples) == (
        py.imu_isolations,
        py.imu_recoveries,
        py.rejected_samples,
    )
    assert float(np.max(np.abs(c.tau_cmd - py.tau_cmd))) <= TOL[True] * design.tau_max
