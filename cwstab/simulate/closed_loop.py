"""The closed loop: a controller, a plant and a scenario, sample by sample → :class:`SimResult`.

At each sample k (t_k = k·Ts): record the true θ, time ``controller.step(y_k)`` with
``time.perf_counter_ns``, record the command and the controller's wind estimate, then advance
the plant one sample with the command (it reaches the wing after the plant's delay).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from cwstab.config import Settings
from cwstab.config.sensors import resolved_imus
from cwstab.controllers.base import Controller
from cwstab.errors import ConfigError, SimulationError
from cwstab.model import RollModel
from cwstab.ranges import check_model_for_settings, check_run_samples
from cwstab.sensors import SensorChannel, SensorSuite, control_imu, is_plain
from cwstab.simulate.faults import BlockFaults, FaultChannel
from cwstab.simulate.motors import MotorPlant
from cwstab.simulate.plant import ImuNoise, Plant, SimplePlant
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray

ProgressFn = Callable[[int], None]
"""Called with the number of samples simulated since the last call."""


@dataclass(frozen=True, eq=False)
class SimResult:
    """One closed-loop run, sampled at the controller rate (arrays of length n).

    Attributes
    ----------
    scenario, controller, plant : str
        Names.
    Ts : float
        Sample time, s.
    arm_m : float
        Wingtip arm d/2, m.
    tau_max : float
        Actuator limit, N·m.
    edges : (e,) array
        Disturbance-change times of the scenario, s.
    t : array
        Sample times, s.
    theta, theta_meas : array
        True and measured (noisy) roll angle, rad.
    tip : array
        True wingtip displacement θ·d/2, m.
    tau_cmd : array
        Saturated command returned by the controller, N·m.
    tau_applied : array
        Torque acting on the wing at t_k (delayed, saturated; the motors' for the motor plant), N·m.
    tau_w, tau_w_hat : array
        True wind torque and the controller's estimate (NaN for the PID), N·m.
    step_ns : int array
        Wall time of each ``controller.step``, ns.
    qp_fallbacks : int
        QP failures that fell back to the explicit law during the run.
    noise_sigma_rad : float
        IMU noise σ of the run, rad (the settling band's floor is σ·d/2).
    rejected_samples : int
        Readings the controller's sensor gate rejected (cwstab.safety).
    sensor_failures : int
        Sensor failures the gate declared.
    faulted_samples : int
        Samples the scenario's sensor faults corrupted (``theta_meas`` holds what the controller saw).
    sensors : mapping of str to SensorChannel
        Every configured channel (``[sensors]``), time-stamped at its IMU's rate: ``sensors["imu0.rate"].t``
        (s) and ``.value`` (rad or rad/s; before the scenario's sensor faults). The default is ``imu0.angle``
        at the control rate (equal to ``theta_meas`` without faults).
    imu_isolations, imu_recoveries : int or None
        Times the two-IMU estimator isolated an IMU / re-admitted it (:mod:`cwstab.estimators.imu.isolation`);
        None when no such estimator ran.
    imu_isolated : (n,) int8 array or None
        Per control sample, after the step: bit i set while IMU i is isolated (None as above).
    """

    scenario: str
    controller: str
    plant: str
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
    tau_w: FloatArray
    tau_w_hat: FloatArray
    step_ns: np.ndarray
    qp_fallbacks: int
    noise_sigma_rad: float = 0.0
    rejected_samples: int = 0
    sensor_failures: int = 0
    faulted_samples: int = 0
    sensors: Mapping[str, SensorChannel] = field(default_factory=dict)
    imu_isolations: int | None = None
    imu_recoveries: int | None = None
    imu_isolated: np.ndarray | None = None


def make_plant(model: RollModel, settings: Settings, Ts: float) -> Plant:
    """The plant ``settings.sim.plant`` names, with the plant parameters of ``model``.

    Parameters
    ----------
    model : RollModel
        The plant's J, K, B, Td (Td unused by the motor plant).
    settings : Settings
        Wing (span, τmax), noise, sim (plant kind, substeps) and motor settings.
    Ts : float
        The controller's sample time, s.
    """
    check_model_for_settings(model, settings, Ts=Ts, delay=False)
    noise = ImuNoise(np.deg2rad(settings.noise.imu_sigma_deg), settings.noise.seed)
    if settings.sim.plant == "motors":
        return MotorPlant(
            model,
            Ts,
            settings.wing.tau_max_Nm,
            settings.wing.arm_m,
            settings.motors,
            noise,
            settings.sim.substeps,
        )
    return SimplePlant(model, Ts, settings.wing.tau_max_Nm, noise, settings.sim.substeps)


def loop_samples(name: str, Ts: float, plant_Ts: float, duration_s: float) -> tuple[float, int]:
    """``(Ts, n)`` of a closed loop of controller ``name`` (sample time ``Ts``, s) over ``duration_s`` (s) from t = 0:
    n = round(duration/Ts) + 1 samples.

    Raises
    ------
    ConfigError
        The plant's sample time ``plant_Ts`` (s) is not the controller's, or the run is longer than
        :data:`cwstab.ranges.MAX_RUN_SAMPLES`.
    """
    if abs(plant_Ts - Ts) > 1e-12 * Ts:
        raise ConfigError(f"plant Ts {plant_Ts} differs from the controller {name!r} Ts {Ts}")
    n = round(duration_s / Ts) + 1
    check_run_samples(name, n, Ts)  # the budget of cwstab.ranges, before any array is allocated
    return Ts, n


def simulate(
    controller: Controller,
    plant: Plant,
    scenario: Scenario,
    settings: Settings,
    *,
    progress: ProgressFn | None = None,
    progress_every: int = 100,
) -> SimResult:
    """Run ``controller`` against ``plant`` under ``scenario`` from rest.

    Parameters
    ----------
    controller : Controller
        Reset before the run.
    plant : Plant
        Must have the controller's sample time.
    scenario : Scenario
        Disturbance and duration; n = round(duration/Ts) + 1 samples from t = 0.
    settings : Settings
        For the wing geometry, τmax and the noise level recorded in the result.
    progress : callable, optional
        Called with the number of new samples every ``progress_every`` samples and at the end.

    The scenario's sensor faults (``scenario.sensor``) corrupt the plant's noisy reading before the
    controller sees it.

    Raises
    ------
    ConfigError
        The scenario's wind torque is not finite (e.g. a weight that overflows).
    SimulationError
        The run diverged: the true roll angle became non-finite (a diverged run is not a metric).
    """
    Ts, n = loop_samples(controller.name, controller.Ts, plant.Ts, scenario.duration_s)
    t = np.arange(n, dtype=float) * Ts

    def tau_w_fn(tt: FloatArray) -> FloatArray:
        return scenario.tau_w(tt, settings)

    tw = scenario.tau_w(t, settings)
    if not np.all(np.isfinite(tw)):
        k_bad = int(np.flatnonzero(~np.isfinite(tw))[0])
        raise ConfigError(
            f"scenarios.{scenario.name}: the wind torque is not finite at t = {t[k_bad]:g} s "
            "(a weight, torque or speed beyond the float range)"
        )
    sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    ctl = control_imu(imus).index
    faults = scenario.sensor
    if faults:  # a fault on an IMU or channel the config does not have: one line, before anything runs
        faults.check({m.index: m.channels for m in imus}, ctl)
    on_angle = faults.select(ctl, "angle", ctl)
    channel = FaultChannel(on_angle, t) if on_angle else None
    names = tuple(getattr(controller, "channels", ()))  # an estimator that reads the IMU channels itself
    suite = None if is_plain(imus, sigma) and not names else SensorSuite(imus, settings.noise.seed, Ts, n)
    fast = BlockFaults(faults, suite.control_imu, names, Ts, n) if names and suite is not None and faults else None
    iso = getattr(getattr(controller, "estimator", None), "isolation", None) if names else None
    isolated = np.zeros(n, dtype=np.int8) if iso is not None else None
    controller.reset()
    y = plant.reset(tau_w_fn, n)
    theta = np.empty(n)
    rate = np.zeros(n)
    raw = np.empty(n)
    meas = np.empty(n)
    cmd = np.empty(n)
    applied = np.empty(n)
    what = np.empty(n)
    step_ns = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    step = controller.step
    last = 0
    for k in range(n):
        theta[k] = plant.theta
        if suite is not None:  # configured sensors: the controllers' angle from the true motion (sensors.py)
            rate[k] = _true_rate(plant)
            y = suite.control_angle(k, theta, rate)
        raw[k] = y
        if channel is not None:
            y = channel(k, y)
        if names:
            assert suite is not None
            block = suite.block(k, names, theta, rate)
            if fast is not None:
                y = fast(k, block)
        meas[k] = y
        c0 = clock()
        if names:
            controller.sense(block)  # type: ignore[attr-defined]
        u = step(y)
        step_ns[k] = clock() - c0
        cmd[k] = u
        what[k] = controller.tau_w_hat
        if iso is not None:
            isolated[k] = iso.mask  # type: ignore[index]
        y = plant.advance(u)
        applied[k] = plant.applied
        if progress is not None and k - last + 1 >= progress_every:
            progress(k - last + 1)
            last = k + 1
    if progress is not None and n > last:
        progress(n - last)
    bad = ~np.isfinite(theta)
    if np.any(bad):
        k_bad = int(np.flatnonzero(bad)[0])
        raise SimulationError(
            f"scenario {scenario.name!r}, controller {controller.name!r}: the simulation diverged "
            f"(roll angle not finite at t = {t[k_bad]:g} s); check the model and the scenario's magnitudes"
        )
    arm = settings.wing.arm_m
    sensors = {"imu0.angle": SensorChannel(t, raw, "rad")} if suite is None else suite.channels(theta, rate)
    return SimResult(
        scenario=scenario.name,
        controller=controller.name,
        plant=plant.name,
        Ts=Ts,
        arm_m=arm,
        tau_max=settings.wing.tau_max_Nm,
        edges=scenario.edges(),
        t=t,
        theta=theta,
        theta_meas=meas,
        tip=theta * arm,
        tau_cmd=cmd,
        tau_applied=applied,
        tau_w=tw,
        tau_w_hat=what,
        step_ns=step_ns,
        qp_fallbacks=int(controller.qp_fallbacks),
        noise_sigma_rad=sigma if suite is None else suite.control_imu.angle_sigma,
        rejected_samples=int(controller.rejected_samples),
        sensor_failures=int(controller.sensor_failures),
        faulted_samples=faults.touched(t) if faults else 0,
        sensors=sensors,
        imu_isolations=None if iso is None else int(iso.isolations),
        imu_recoveries=None if iso is None else int(iso.recoveries),
        imu_isolated=isolated,
    )


def _true_rate(plant: Plant) -> float:
    """The plant's true roll rate now, rad/s (``rate``, or the motor plant's ``state[1]``)."""
    r = getattr(plant, "rate", None)
    if r is None:
        return float(plant.state[1])  # type: ignore[attr-defined]
    return float(r)
