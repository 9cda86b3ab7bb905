"""The batched closed loop: N simple plants, their sensor gates and controllers stepped at once as arrays.

The same closed loop as :func:`cwstab.simulate.closed_loop.simulate` with :class:`SimplePlant`, for N plants
with their own J, K, B, Td, IMU-noise seed and (optionally) their own disturbance, each row of every array
being one sample of an ensemble. The controllers share one design (the design model is the same for the whole
ensemble; the plants differ), their state is per row. Same trajectories as the single-run simulator for the
same plant and seed (tests/test_batch.py checks 1e-9 relative on a sample of plants, all three controllers).

Public API
----------
``PlantBatch(J, K, B, Td)``
    The N plants' parameters (arrays, SI); ``PlantBatch.from_models([...])``, ``.model(i)``.
``BatchSimplePlant(plants, Ts, tau_max, substeps=20)``
    Exact ZOH per plant, fractional delay per plant (the same piece split as ``SimplePlant``),
    ``reset(tau_w, n_samples, sigma_rad, seeds) -> y0``, ``advance(tau) -> y``, ``.theta``, ``.applied``.
(The plants live in :mod:`cwstab.simulate.batch_plant`, the controllers in their families'
``cwstab/controllers/<family>/batch.py``, the gate in :mod:`cwstab.controllers.batch_gate`; re-exported here.)

``BatchGate(params, n)``
    :class:`cwstab.safety.SensorGate`, vectorised, same rules in the same order.
``BatchPID(settings, tau_max, gate, n)``, ``BatchMPC(design, n, constrained=False)``, ``BatchPIDFF(design, pid, n)``
    ``reset()``, ``step(y) -> tau`` on (N,) arrays; counters ``rejected``, ``failures``, ``qp_fallbacks`` (N,).
``make_batch_controller(name, design_model, settings, n)``
    The batched law of a registered controller (its spec's ``batch``; the constrained MPC solves with DAQP).
``simulate_batch(controller, plant, tau_w, duration_s, sigma_rad, seeds, *, edges=(), scenario="")``
    → :class:`BatchResult` (arrays (N, n) at the controller rate).
``run_batch(name, design_model, settings, plants, scenario, seeds, tau_w=None)``
    The one call: build controller and plant, simulate the scenario (``tau_w`` overrides its disturbance,
    e.g. per-sample turbulence, see :func:`cwstab.simulate.turbulence.batch_torque`).
``cwstab.metrics_batch.batch_metrics(result, spec=None) -> dict[str, ndarray]``
    Every metric of ``metrics.csv`` (plus the gate's counters and the RMS torque) per row, computed as
    :func:`cwstab.metrics.compute_metrics` does (in its own module: metrics imports the simulator).

Sensor faults: ``run_batch`` passes the scenario's (``scenario.sensor``, :mod:`cwstab.simulate.faults`) to
``simulate_batch(faults=...)``, which applies them as the single run does — the same events on every row, on the
controllers' angle at the control rate or, for the IMU estimator, on its channels at the IMU rate
(tests/test_batch_faults.py: rows equal single runs to 1e-12 relative, the same counts).

Arrays are time-major, (n, N): axis 0 is time, axis 1 the rows. Disturbance functions (``BatchTorqueFn``)
take times (n,) or (n, N) and return τw in N·m (see its docstring): a named scenario's ``tau_w`` works unchanged.

Determinism: every per-row quantity is computed with element-wise operations only (no BLAS reductions across
rows), so a row's trajectory does not depend on N or on which rows share its chunk; the constrained MPC's
QP is solved row by row. Element-wise numpy arithmetic in the same order as the scalar code is what makes
the trajectories equal to the single-run ones to rounding.

Constrained MPC: the unconstrained optimum ``U* = K_full F`` is the QP's optimum whenever it satisfies every
input and output bound (σ = 0, no bound active; the QP is strictly convex). Rows where it does (checked
vectorised, with a 1e-9 margin) take the explicit law; only the others are solved with DAQP (one warm-started
:class:`~cwstab.controllers.mpc.qp_daqp.DaqpQP` workspace per controller), as in flight. ``qp_solves`` counts them.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.config.sensors import ResolvedImu
from cwstab.controllers.batch_gate import BatchGate
from cwstab.controllers.context import BuildContext
from cwstab.controllers.mpc import BatchMPC
from cwstab.controllers.pid import BatchPID
from cwstab.controllers.pid_ff import BatchPIDFF
from cwstab.controllers.registry import BATCH_NAMES, BatchController, batch_controller
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.ranges import check_run_samples
from cwstab.sensors import BatchAngle, BatchSensors, control_imu
from cwstab.simulate.batch_plant import BatchSimplePlant, BatchTorqueFn, PlantBatch, noise_batch
from cwstab.simulate.closed_loop import loop_samples
from cwstab.simulate.faults import BlockFaults, FaultChannel, SensorFaults
from cwstab.simulate.scenarios import NO_FAULTS, Scenario
from cwstab.validate import BoolArray, FloatArray, IntArray

__all__ = [
    "BATCH_NAMES",
    "BatchController",
    "BatchGate",
    "BatchMPC",
    "BatchPID",
    "BatchPIDFF",
    "BatchResult",
    "BatchSimplePlant",
    "BatchTorqueFn",
    "BoolArray",
    "IntArray",
    "PlantBatch",
    "SharedTorque",
    "batch_sensor",
    "make_batch_controller",
    "noise_batch",
    "run_batch",
    "simulate_batch",
]


@dataclass(frozen=True, eq=False)
class BatchResult:
    """N closed-loop runs of one controller on one scenario; time-major arrays (n, N) at the controller rate.

    Attributes mirror :class:`cwstab.simulate.closed_loop.SimResult`; the counters are (N,) arrays and
    ``step_ns`` is the wall time of one batched controller step divided by N (amortised per row), ns.
    ``faulted_samples`` (the scenario's sensor faults, the same on every row) is one int; ``imu_isolations``,
    ``imu_recoveries`` are (N,) with the two-IMU estimator, else None.
    """

    scenario: str
    controller: str
    Ts: float
    arm_m: float
    tau_max: float
    edges: FloatArray
    t: FloatArray
    theta: FloatArray
    theta_meas: FloatArray
    tip: FloatArray
    tau_cmd: FloatArray
    tau_applied: FloatArray
    tau_w_hat: FloatArray
    step_ns: FloatArray
    qp_fallbacks: IntArray
    rejected_samples: IntArray
    sensor_failures: IntArray
    qp_solves: int
    noise_sigma_rad: float
    faulted_samples: int = 0
    imu_isolations: IntArray | None = None
    imu_recoveries: IntArray | None = None


def make_batch_controller(
    name: str,
    model: RollModel,
    settings: Settings,
    n: int,
    design: EstimationMPCDesign | None = None,
) -> BatchController:
    """The batched controller ``name`` designed on ``model`` with ``settings`` (or running ``design``), n rows."""
    return batch_controller(name, BuildContext(model, settings, design), n)


def simulate_batch(
    controller: BatchController,
    plant: BatchSimplePlant,
    tau_w: BatchTorqueFn,
    duration_s: float,
    sigma_rad: float,
    seeds: IntArray,
    *,
    arm_m: float,
    edges: FloatArray | Sequence[float] = (),
    scenario: str = "",
    full: bool = False,
    sensor: ResolvedImu | None = None,
    imus: tuple[ResolvedImu, ...] | None = None,
    faults: SensorFaults = NO_FAULTS,
) -> BatchResult:
    """Run N closed loops from rest for ``duration_s`` (n = round(duration/Ts) + 1 samples).

    Parameters
    ----------
    controller : BatchPID or BatchMPC
        Reset before the run; its rows are the plant's.
    plant : BatchSimplePlant
        Same sample time as the controller.
    tau_w : BatchTorqueFn
        The disturbance, N·m.
    duration_s : float
        Simulated time, s.
    sigma_rad : float
        IMU noise σ, rad.
    seeds : (N,) int array
        Noise seed per row.
    arm_m : float
        Wingtip arm d/2, m.
    edges : array
        Disturbance-change times, s (for the settling metrics).
    scenario : str
        Name recorded in the result.
    full : bool
        Also record the measured θ and the wind estimates (otherwise they are empty (0, N) arrays).
    sensor : ResolvedImu, optional
        The ``[sensors]`` IMU the controllers read when it is not today's angle (:func:`batch_sensor`): its
        angle from the true motion (:class:`cwstab.sensors.BatchAngle`) replaces the plant's noisy θ.
    imus : tuple of ResolvedImu, optional
        Every configured IMU: a controller that reads IMU channels (``channels``, the IMU estimator) gets their
        blocks each sample (:class:`cwstab.sensors.BatchSensors`, the single run's numbers per row).
    faults : SensorFaults
        The scenario's sensor faults (``scenario.sensor``), the same events on every row, applied as
        :func:`cwstab.simulate.closed_loop.simulate` applies them: on the controllers' angle at the control rate
        (:class:`~cwstab.simulate.faults.FaultChannel` over the rows) and, for a controller that reads IMU
        channels, on every channel of its blocks at the IMU rate (:class:`~cwstab.simulate.faults.BlockFaults`).

    Raises
    ------
    ConfigError
        A fault on an IMU or channel that ``imus`` does not declare (:meth:`SensorFaults.check`).
    """
    Ts, n = loop_samples(controller.name, controller.Ts, plant.Ts, duration_s)
    if controller.n != plant.n:
        raise ConfigError(f"controller has {controller.n} rows, plant {plant.n}")
    N = plant.n
    check_run_samples(controller.name, n, Ts, N)
    controller.reset()
    theta = np.empty((n, N))
    meas = np.empty((n if full else 0, N))
    cmd = np.empty((n, N))
    applied = np.empty((n, N))
    what = np.empty((n if full else 0, N))
    step_ns = np.empty(n)
    clock = time.perf_counter_ns
    reader = None if sensor is None else BatchAngle(sensor, np.asarray(seeds, dtype=np.int64), Ts, n)
    names: tuple[str, ...] = tuple(getattr(controller, "channels", ()))  # the IMU estimator reads its channels
    suite = None
    if names:
        assert imus is not None, "a controller that reads IMU channels needs the IMUs (run_batch passes them)"
        suite = BatchSensors(imus, np.asarray(seeds, dtype=np.int64), Ts, n)
    rate = np.zeros((n, N) if reader is not None or suite is not None else (0, N))
    channel, fast = _fault_channels(faults, imus, names, Ts, n)
    with np.errstate(invalid="ignore", over="ignore"):
        y = plant.reset(tau_w, n, sigma_rad, seeds)
        for k in range(n):
            theta[k] = plant.theta
            if reader is not None or suite is not None:
                rate[k] = plant.rate
            if reader is not None:
                y = reader.read(k, theta, rate)
            if channel is not None:
                y = channel(k, y)
            if suite is not None:
                block = suite.block(k, names, theta, rate)
                if fast is not None:
                    y = fast(k, block)
                controller.sense(block)  # type: ignore[attr-defined]
            if full:
                meas[k] = y
            c0 = clock()
            u = controller.step(y)
            step_ns[k] = (clock() - c0) / max(N, 1)
            cmd[k] = u
            if full:
                what[k] = controller.tau_w_hat
            y = plant.advance(u)
            applied[k] = plant.applied
    ed = np.asarray(edges, dtype=float)
    iso = getattr(getattr(controller, "gate", None), "isolation", None) if names else None
    return BatchResult(
        scenario=scenario,
        controller=controller.name,
        Ts=Ts,
        arm_m=arm_m,
        tau_max=plant.tau_max,
        edges=ed[(ed >= 0.0) & (ed < duration_s)],
        t=np.arange(n, dtype=float) * Ts,
        theta=theta,
        theta_meas=meas,
        tip=theta * arm_m,
        tau_cmd=cmd,
        tau_applied=applied,
        tau_w_hat=what,
        step_ns=step_ns,
        qp_fallbacks=controller.qp_fallbacks.copy(),
        rejected_samples=controller.rejected.copy(),
        sensor_failures=controller.failures.copy(),
        qp_solves=int(controller.qp_solves),
        noise_sigma_rad=float(sigma_rad),
        faulted_samples=faults.touched(np.arange(n, dtype=float) * Ts) if faults else 0,
        imu_isolations=None if iso is None else np.asarray(iso.isolations, dtype=np.int64).copy(),
        imu_recoveries=None if iso is None else np.asarray(iso.recoveries, dtype=np.int64).copy(),
    )


def _fault_channels(
    faults: SensorFaults, imus: tuple[ResolvedImu, ...] | None, names: tuple[str, ...], Ts: float, n: int
) -> tuple[FaultChannel | None, BlockFaults | None]:
    """The faults of a batched run: on the controllers' angle (control rate), or on the blocks of a controller
    that reads IMU channels (IMU rate; its angle is the block's); a refused IMU or channel raises first."""
    if not faults:
        return None, None
    imus = imus if imus is not None else ()
    declared = {m.index: m.channels for m in imus} if imus else {0: ("angle",)}
    ctl = control_imu(imus).index if imus else 0
    faults.check(declared, ctl)  # a fault on an IMU or channel the config lacks: one line, before the run
    if names:
        assert imus, "a controller that reads IMU channels needs the IMUs"
        return None, BlockFaults(faults, control_imu(imus), names, Ts, n)
    on_angle = faults.select(ctl, "angle", ctl)
    return (FaultChannel(on_angle, np.arange(n, dtype=float) * Ts) if on_angle else None), None


def run_batch(
    name: str,
    model: RollModel,
    settings: Settings,
    plants: PlantBatch,
    scenario: Scenario,
    seeds: IntArray,
    tau_w: BatchTorqueFn | None = None,
    design: EstimationMPCDesign | None = None,
    full: bool = False,
) -> BatchResult:
    """Controller ``name`` designed on ``model`` against ``plants`` under ``scenario``, one noise seed per row.

    ``settings`` gives τmax, the arm, the substeps and the IMU σ (``noise.imu_sigma_deg``); ``tau_w``
    replaces the scenario's disturbance (e.g. per-row turbulence).
    """
    ctrl = make_batch_controller(name, model, settings, plants.n, design)
    plant = BatchSimplePlant(plants, ctrl.Ts, settings.wing.tau_max_Nm, settings.sim.substeps)

    shared = SharedTorque(scenario, settings, ctrl.Ts / settings.sim.substeps)
    sigma, sensor = batch_sensor(settings, ctrl.Ts)
    from cwstab.config.sensors import resolved_imus

    imus = resolved_imus(settings.sensors, ctrl.Ts, settings.noise.imu_sigma_deg)
    return simulate_batch(
        ctrl,
        plant,
        tau_w or shared,
        scenario.duration_s,
        sigma,
        seeds,
        arm_m=settings.wing.arm_m,
        edges=scenario.edges(),
        scenario=scenario.name,
        full=full,
        sensor=sensor,
        imus=imus,
        faults=scenario.sensor,
    )


def batch_sensor(settings: Settings, Ts: float) -> tuple[float, ResolvedImu | None]:
    """``(σ, imu)`` of the angle the batched controllers read: today's measurement (``imu`` None) with σ rad,
    or the ``[sensors]`` IMU whose angle they read when it is not today's (fast, late, quantised or not imu0's).

    The batched engine measures only the controllers' angle (:class:`cwstab.sensors.BatchAngle`, equal to the
    single run's); the other channels are not consumed by any controller yet.
    """
    from cwstab.config.sensors import resolved_imus
    from cwstab.sensors import is_plain

    sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
    if settings.sensors.is_default:
        return sigma, None
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    m = control_imu(imus)
    if m.index == 0 and is_plain((dataclasses.replace(m, channels=("angle",)),), m.angle_sigma):
        return m.angle_sigma, None
    return m.angle_sigma, m


class SharedTorque:
    """A scenario's τw(t) for every row (a :data:`BatchTorqueFn`).

    ``constant_on_pieces`` is True when τw is piecewise constant with every change on the plant's piece grid
    (weight or torque steps, held wind speeds at multiples of Ts/substeps: all built-in steps), which lets the
    plant skip the per-row evaluation of its split pieces (their value is the grid piece's, exactly).
    """

    per_row = False

    def __init__(self, scenario: Scenario, settings: Settings, piece_s: float) -> None:
        from cwstab.simulate.scenarios import TorqueSteps, WeightSteps, WindSpeed

        self.scenario = scenario
        self.settings = settings
        d = scenario.disturbance
        held = False
        if isinstance(d, WeightSteps | TorqueSteps) or (isinstance(d, WindSpeed) and d.interpolation == "step"):
            x = np.asarray(d.times_s, dtype=float) / piece_s
            held = bool(np.all(np.abs(x - np.round(x)) <= 1e-9 * np.maximum(1.0, np.abs(x))))
        self.constant_on_pieces = held

    def __call__(self, t: FloatArray) -> FloatArray:
        """τw (N·m) at times t (s), any shape."""
        return self.scenario.tau_w(t, self.settings)
