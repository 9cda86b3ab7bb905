"""The IMU estimator's exported C (``[observer] sensors = "all"``) does what the Python estimator does.

Angle + gyro of one IMU at the control rate (10 Hz) and at 100 Hz (ratio 10): the compiled C (host gcc, strict
warnings, ctypes), fed every IMU sample through ``cwstab_imu_sample`` and stepped by ``cwstab_step``, runs in
closed loop against the same plant, scenarios and seeded sensors as the Python controller; the commands agree to
1e-9 τmax (double) and 1e-3 τmax (float32) on every scenario of the wing, the sensor-fault one too, with the
same rejection and failure counts. Garbage readings (NaN, ±inf, 1e30, random bit patterns) never give a
non-finite or out-of-range command, and the C decides on them as Python does.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daqp_helpers import DaqpObjects
from imu_helpers import as_received, corrupt

from cwstab.config import Settings
from cwstab.config.sensors import ImuSettings, SensorSettings
from cwstab.controllers.mpc import EstimationMPC
from cwstab.controllers.mpc.qp_daqp import DaqpQP
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.estimators.imu.c import C_FILES
from cwstab.export.c_build import CController, compile_shared
from cwstab.export.c_controller import write_controller_sources
from cwstab.export.c_header import HEADER_NAME, render_gains_header
from cwstab.model import RollModel
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import select_scenarios
from cwstab.verify.ctypes_controller import CompiledController

pytestmark = [pytest.mark.slow, pytest.mark.c]  # C builds and closed-loop runs (still part of make test)

SIGMA = math.radians(0.1)
RATES = (10.0, 100.0)
TOL = {False: 1e-3, True: 1e-9}  # × τmax, float32 / double
CROP_S = 42.0
"""Each scenario is run for its first 42 s at most: every one keeps its first edges (the square gust its on and
off edges, the wind profile three changes, the sensor faults all), at 59 % of the simulated time of the whole
runs: the arithmetic compared is the same at every sample, and the C's worst errors (docs/export.md) were found
in the first seconds after an edge."""


def imu_settings(rate_hz: float) -> Settings:
    """The wing with angle + gyro of one IMU at ``rate_hz`` (the settings of tests/test_imu_estimator.py)."""
    s = Settings()
    obs = replace(s.observer, method="kalman", sensors="all", R=SIGMA**2, Q=(0.0, 0.0, 1e3))
    sens = SensorSettings(imu=(ImuSettings(channels=("angle", "rate"), rate_hz=rate_hz),))
    return replace(s, observer=obs, sensors=sens)


@pytest.fixture(scope="module")
def designs() -> dict[float, EstimationMPCDesign]:
    return {r: design_estimation_mpc(RollModel.nominal(), imu_settings(r)) for r in RATES}


@pytest.fixture(scope="module")
def libs(
    tmp_path_factory: pytest.TempPathFactory,
    designs: dict[float, EstimationMPCDesign],
    daqp_src: Path,
    daqp_objects: DaqpObjects,
) -> dict[tuple[float, bool, bool], Path]:
    """(rate, constrained, double) → shared library (strict warnings, -Werror)."""
    out: dict[tuple[float, bool, bool], Path] = {}
    for rate, design in designs.items():
        for double in (False, True):
            d = tmp_path_factory.mktemp(f"imu{rate:g}-{'double' if double else 'float'}")
            (d / HEADER_NAME).write_text(render_gains_header(design, "imu-test", double=double))
            written = {p.name for p in write_controller_sources(d, double=double, design=design)}
            assert set(C_FILES) <= written
            for con in (False, True):
                with daqp_objects.lock() as cache:
                    out[(rate, con, double)] = compile_shared(
                        d, daqp_src, double=double, constrained=con, daqp_cache=cache
                    )
    return out


def test_the_designs_are_the_multi_rate_ones(designs: dict[float, EstimationMPCDesign]) -> None:
    for rate, design in designs.items():
        assert design.sensing is not None
        assert design.sensing.ratio == round(rate / 10.0)
        assert design.sensing.channel_names == ("imu0.angle", "imu0.rate")
        assert design.sensing.aug.n == 4  # θ, θ', τw and the gyro's bias


@pytest.mark.slow
@pytest.mark.parametrize("constrained", [False, True], ids=["unconstrained", "constrained"])
@pytest.mark.parametrize("rate", RATES, ids=["10Hz", "100Hz"])
def test_c_equals_python_on_every_scenario(
    designs: dict[float, EstimationMPCDesign],
    libs: dict[tuple[float, bool, bool], Path],
    rate: float,
    constrained: bool,
) -> None:
    """Closed loop, the same seeded sensors: the C's commands are Python's, float32 and double."""
    design, s = designs[rate], imu_settings(rate)
    ctrls = {dbl: CompiledController(libs[(rate, constrained, dbl)], design) for dbl in (False, True)}
    worst = {False: (0.0, ""), True: (0.0, "")}
    scenarios = [replace(sc, duration_s=min(sc.duration_s, CROP_S)) for sc in select_scenarios(s)]
    assert any(sc.sensor for sc in scenarios)  # the sensor-fault scenario is among them
    rejected = 0
    for sc in scenarios:
        py = simulate(
            EstimationMPC(design, DaqpQP(design.qp) if constrained else None),
            make_plant(design.model, s, design.Ts),
            sc,
            s,
        )
        for dbl, ctrl in ctrls.items():
            c = simulate(ctrl, make_plant(design.model, s, design.Ts), sc, s)
            err = float(np.max(np.abs(c.tau_cmd - py.tau_cmd))) / design.tau_max
            if err > worst[dbl][0]:
                worst[dbl] = (err, sc.name)
            assert (c.rejected_samples, c.sensor_failures) == (py.rejected_samples, py.sensor_failures), sc.name
            assert c.qp_fallbacks == py.qp_fallbacks == 0
            assert np.all(np.abs(c.tau_cmd) <= design.tau_max)
        rejected += py.rejected_samples
    assert rejected > 0  # the gates were exercised
    kind = "constrained" if constrained else "unconstrained"
    for dbl, (err, where) in worst.items():
        prec = "double" if dbl else "float32"
        print(f"\nIMU {rate:g} Hz {kind} {prec}: max |tau_C - tau_Py| {err:.3e} tau_max ({where})")
        assert err <= TOL[dbl], (dbl, where)


def _garbage_blocks(ratio: int, n: int, seed: int, double: bool) -> np.ndarray:
    """``n`` blocks ``(ratio, 2)``: a noisy oscillation with runs of NaN, ±inf, 1e30, stuck values and random bits."""
    rng = np.random.default_rng(seed)
    j = np.arange(n * ratio) / ratio
    y = np.stack([0.01 * np.sin(j / 7.0), 0.01 / 7.0 * np.cos(j / 7.0)], axis=1) + SIGMA * rng.standard_normal(
        (n * ratio, 2)
    )
    for _ in range(n // 4):
        a = int(rng.integers(0, n * ratio - 20))
        kind = int(rng.integers(0, 4))
        col = int(rng.integers(0, 2))
        corrupt(y, a, [col], kind, rng, double=double, special_max=20, stuck_max=30)
    return as_received(y, double).reshape(n, ratio, 2)


@pytest.mark.parametrize("double", [False, True], ids=["float32", "double"])
@pytest.mark.parametrize("rate", RATES, ids=["10Hz", "100Hz"])
def test_garbage_readings_stay_safe_and_agree(
    designs: dict[float, EstimationMPCDesign], libs: dict[tuple[float, bool, bool], Path], rate: float, double: bool
) -> None:
    """Open loop on garbage: the C's commands finite, within ±τmax, equal to Python's, the same counts."""
    design = designs[rate]
    assert design.sensing is not None
    r = design.sensing.ratio
    blocks = _garbage_blocks(r, 150, seed=int(rate) + double, double=double)
    py = EstimationMPC(design, DaqpQP(design.qp))
    c = CController(libs[(rate, True, double)])
    worst = 0.0
    for k, b in enumerate(blocks):
        py.sense(b)
        tau_py = py.step(math.nan)
        for row in b[-1:] if k == 0 else b:
            c.imu_sample(row.tolist())
        tau_c = c.step(0.0)
        assert math.isfinite(tau_c)
        assert abs(tau_c) <= design.tau_max
        assert np.all(np.isfinite(c.imu_state(design.sensing.aug.n)))
        worst = max(worst, abs(tau_c - tau_py))
    assert (c.rejected_samples, c.sensor_failures) == (py.rejected_samples, py.sensor_failures)
    assert c.rejected_samples > 100
    assert worst <= TOL[double] * design.tau_max


def test_the_fast_step_api(
    designs: dict[float, EstimationMPCDesign], libs: dict[tuple[float, bool, bool], Path]
) -> None:
    """One sample before the first step, ``ratio`` per period: more are ignored and counted, fewer are lost ones."""
    design = designs[100.0]
    c = CController(libs[(100.0, False, True)])
    assert c.imu
    assert c.imu_sample([0.0, 0.0]) == 0b11  # both channels accepted
    assert c.imu_sample([0.0, 0.0]) == -1  # a second sample before the first control step: ignored
    assert c.imu_overruns == 1
    c.step(0.0)
    for i in range(10):
        assert c.imu_sample([1e-5 * i]) == 0b01  # the gyro's reading missing (n = 1): rejected
    assert c.imu_sample([1e-4, 0.0]) == -1
    assert c.imu_overruns == 2
    rejected = c.rejected_samples
    assert rejected == 10
    c.step(0.0)
    c.step(0.0)  # a period without samples: 10 lost samples of each channel, predicted over
    assert c.rejected_samples == rejected + 20
    assert np.all(np.isfinite(c.imu_state(design.sensing.aug.n if design.sensing else 0)))
    c.reset()
    assert (c.rejected_samples, c.imu_overruns) == (0, 0)


def test_the_angle_only_library_has_no_fast_step(tmp_path: Path) -> None:
    design = design_estimation_mpc(RollModel.nominal(), Settings())
    (tmp_path / HEADER_NAME).write_text(render_gains_header(design, "x"))
    written = {p.name for p in write_controller_sources(tmp_path, double=False, design=design)}
    assert not set(C_FILES) & written
    assert "CWSTAB_ESTIMATOR" not in (tmp_path / HEADER_NAME).read_text()
    c = CController(compile_shared(tmp_path, None, double=False, constrained=False))
    assert not c.imu


def test_cwstab_design_exports_it_and_compare_c_runs_it(tmp_path: Path, daqp_src: Path) -> None:
    """``cwstab design`` writes the family's C; ``compare --design DIR --c`` checks, compiles and runs it."""
    from cwstab.errors import ExportError
    from cwstab.steps.compare import CompareRequest, compare_step
    from cwstab.steps.design import design_step
    from cwstab.verify.ctypes_controller import check_exported_c

    out = tmp_path / "design"
    run = design_step(None, None, None, out, settings=imu_settings(100.0))
    assert {p.name for p in run.files} >= {*C_FILES, HEADER_NAME}
    header = (out / HEADER_NAME).read_text()
    assert '#define CWSTAB_ESTIMATOR_IMPL "cwstab_imu_impl.h"' in header
    assert header == render_gains_header(run.design, run.content_hash)  # byte for byte: the same design, the same file
    names = ["mpc_constrained"]
    req = CompareRequest(scenarios=["step_15lb"], controllers=names, design_dir=out, workers=1)
    py = compare_step(req).result.runs[("step_15lb", "mpc_constrained")]
    c = compare_step(replace(req, compiled=True)).result.runs[("step_15lb", "mpc_constrained")]
    assert np.max(np.abs(py.tau_cmd - c.tau_cmd)) <= 1e-3 * run.design.tau_max
    impl = out / C_FILES[1]
    impl.write_text(impl.read_text() + "\n/* edited */\n")
    with pytest.raises(ExportError, match=C_FILES[1]):
        check_exported_c(out, run.design, run.content_hash)


def test_the_iteration_bound_samples_the_imu_ensemble(tmp_path: Path) -> None:
    """``--target`` with a model file: the ensemble's batched runs measure every channel the estimator reads."""
    from cwstab.steps.target import ensemble_spec
    from cwstab.verify.qp_bound import EnsembleSpec, cold_iterations, ensemble_states

    model = tmp_path / "model.toml"
    model.write_text(
        "[model]\nJ = 6379.57\nK = 25503.3\nB = 3019.33\nTd = 1.0015\n\n"
        "[stderr]\nJ = 300.0\nK = 2000.0\nB = 300.0\nTd = 0.02\n"
    )
    s = imu_settings(100.0)
    s = replace(s, sweep=replace(s.sweep, samples=6, scenarios=("step_30lb",)))
    design = design_estimation_mpc(RollModel(6379.57, 25503.3, 3019.33, 1.0015), s)
    spec = ensemble_spec(design, s, model)
    assert isinstance(spec, EnsembleSpec)
    ens = ensemble_states(design, s, spec, max_states=500)  # checks each row against the controller's own F
    assert ens.n_met == 6 * 601
    assert np.all(np.isfinite(ens.states))
    its, failures = cold_iterations(design, ens.states)
    assert failures == 0
    assert 1 <= int(its.max()) <= design.qp.iter_cap
