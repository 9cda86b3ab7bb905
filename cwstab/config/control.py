"""The settings of the controllers: the wind-torque observer, the MPC, the PID and the sensor-fault rules.

The defaults are the paper's wing. Loaded from a config file (:func:`cwstab.config.load_settings`), every
setting of :data:`cwstab.config.scale.SCALED_KEYS` the file leaves out scales with the plant instead
(:func:`cwstab.design.defaults.apply_defaults`, docs/design.md): the wing's value on the wing.

``[observer]``, ``[mpc]``, ``[pid]`` and ``[safety]``: frozen dataclasses with documented defaults, each field
checked in ``__post_init__`` (the error names the key; choices come from :mod:`cwstab.registry`).
Re-exported by :mod:`cwstab.config`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from cwstab.errors import ConfigError
from cwstab.registry import CVXPY_SOLVERS, DISTURBANCE_MODELS, OBSERVERS, QP_BACKENDS, names, structure_params
from cwstab.validate import check_choice, check_int, check_scalar


def _declared(name: str) -> float:
    """The declared default of the structure setting ``name`` (:func:`cwstab.registry.structure_params`)."""
    return next(p.default for p in structure_params() if p.name == name)


@dataclass(frozen=True)
class ObserverSettings:
    """The wind-torque observer on x_a = (θ, θ', τw[, the structure's other wind states]) (``disturbance``)."""

    method: str = "place"
    """``"place"`` (pole placement) or ``"kalman"`` (steady-state Kalman gain from the DARE)."""
    poles: tuple[complex, ...] = (0.65, 0.7, 0.75)
    """Observer error eigenvalues for ``method = "place"`` (inside the unit disc), one per observer state:
    3 with ``disturbance = "constant"``, 4 with ``"ramp"`` or ``"gust"`` (the structure's ``n_states``)."""
    Q: tuple[float, ...] = (1e-4, 0.15, 3e8)
    """Kalman process-noise covariance diagonal, units (rad², (rad/s)², (N·m)²[, (N·m/s)²]); one per observer state."""
    R: float = 0.01
    """Kalman measurement-noise variance, rad²."""
    wind_filter_tau_s: float = 0.3
    """Time constant of the first-order low-pass on the estimated wind torque, s (0 = off)."""
    disturbance: str = "constant"
    """Wind-torque model of the observer and the MPC prediction: a name of :data:`cwstab.registry.DISTURBANCE_MODELS`,
    ``"constant"`` (the paper's), ``"ramp"`` (a torque rate ṙ persisting with ``rate_tau_s``) or ``"gust"`` (a
    decaying gust over a mean wind, ``gust_tau_s``); docs/control.md."""
    rate_tau_s: float = _declared("rate_tau_s")
    """Persistence of the estimated torque rate (ramp model): ``ṙ(k+1) = exp(−Ts/rate_tau_s) ṙ(k)``, s. Declared
    (default, range, scaling) with its structure's registry line; a field of its own because it predates
    :attr:`params`."""
    sensors: str = "angle"
    """What the observer reads: ``"angle"`` (the paper's: the control IMU's angle once per control period) or
    ``"all"`` (every ``[sensors]`` channel at the IMU rate, a gyro bias state per gyro; needs ``method =
    "kalman"``; :mod:`cwstab.estimators.imu`, docs/control.md)."""
    bias_tau_s: float = 0.0
    """Time constant the IMU filter tracks a gyro bias with, s (``sensors = "all"``; 0: 100 control samples)."""
    params: tuple[tuple[str, float], ...] = ()
    """The other settings the wind-torque structures declare (``[observer] <name> = value``, each declared with
    its structure's line of :data:`cwstab.registry.DISTURBANCE_MODELS`), as ``(name, value)`` pairs; one left out
    has its declared default (:meth:`param`). No config edit for a new one."""

    def __post_init__(self) -> None:
        check_choice("observer.method", self.method, names(OBSERVERS))
        check_choice("observer.disturbance", self.disturbance, names(DISTURBANCE_MODELS))
        own = {f.name for f in dataclasses.fields(self)}
        declared = {p.name for p in structure_params()} - own
        seen: set[str] = set()
        for key, _ in self.params:
            if key not in declared or key in seen:
                raise ConfigError(f"observer.{key}: unknown or repeated structure setting (expected one of "
                                  f"{', '.join(sorted(declared)) or 'none'})")  # fmt: skip
            seen.add(key)
        for p in structure_params():
            check_scalar(f"observer.{p.name}", self.param(p.name), low=p.low, high=p.high)
        check_choice("observer.sensors", self.sensors, ("angle", "all"))
        check_scalar("observer.bias_tau_s", self.bias_tau_s, low=0.0, high=1e9)
        check_scalar("observer.wind_filter_tau_s", self.wind_filter_tau_s, low=0.0, high=1e4)
        for i, q in enumerate(self.Q):  # the sign is checked with the matrix (positive semidefinite)
            check_scalar(f"observer.Q[{i}]", q, low=-1e20, high=1e20)
        check_scalar("observer.R", self.R, low=1e-20, high=1e6)

    def param(self, name: str) -> float:
        """The value of the structure setting ``name`` (a field, an entry of :attr:`params` or its declared default)."""
        if name in {f.name for f in dataclasses.fields(self)}:
            return float(getattr(self, name))
        for key, value in self.params:
            if key == name:
                return value
        found = next((p for p in structure_params() if p.name == name), None)
        if found is None:
            raise ConfigError(f"observer.{name}: no wind-torque structure declares this setting")
        return found.default

    def updated(self, **values: Any) -> ObserverSettings:
        """A copy with fields and structure settings (:attr:`params`) replaced by name (``dataclasses.replace``'s
        rule for the fields)."""
        own = {f.name for f in dataclasses.fields(self)}
        extra = {k: float(v) for k, v in values.items() if k not in own}
        kept = tuple((k, v) for k, v in self.params if k not in extra)
        fields_ = {k: v for k, v in values.items() if k in own}
        return dataclasses.replace(self, **fields_, params=(*kept, *extra.items()))


@dataclass(frozen=True)
class MPCSettings:
    """Model predictive controller (cost on the wind-cancelled nominal model)."""

    Ts: float = 0.1
    """Controller sample time, s."""
    Np: int = 30
    """Prediction horizon, samples past the delay."""
    q_theta: float = 1.0
    """Output weight on θ, per (1 mrad)², on each predicted sample."""
    r_torque: float = 1.0
    """Input weight on u, per (100 N·m)²."""
    terminal_weight: float = 20.0
    """Multiplier of the output weight on the last predicted sample."""
    theta_max_rad: float = 0.05
    """Soft output bound |θ| <= theta_max on the predicted roll (constrained MPC), rad."""
    slack_penalty: float = 100.0
    """Exact (L1) penalty on output-bound violation, per unit of theta_max.

    100, not larger: the penalty is still exact on every scenario of the default and stress designs
    (the closed loops equal those at 1e4 to 6e-10 τmax), while 1e4 put O(1e4) terms into the LDP's
    right-hand side, where float32 DAQP could not resolve a just-violated output bound (docs/export.md)."""
    qp_backend: str = "cvxpy"
    """Constrained MPC QP path: ``"cvxpy"`` (the reference) or ``"daqp"`` (the fast direct path)."""
    cvxpy_solver: str = "CLARABEL"
    """Solver behind the cvxpy path: ``"CLARABEL"`` (accurate, default) or ``"OSQP"`` (warm-started)."""
    blocks: tuple[int, ...] = (1, 1, 2, 3, 5, 8, 10)
    """Move blocking: lengths (samples) of the input blocks from the first move on; each block holds
    one free move. They are cut at Np and the last one kept is stretched to Np (``horizon_blocks``).
    Empty: every move is free (Np moves). Applies to the explicit gain and the QP alike. The
    default (7 moves for Np = 30) was chosen by measurement (docs/export.md)."""
    qp_iter_cap: int = 100
    """DAQP iteration limit of one step (Python DAQP path and the C export); reaching it is a counted
    fallback to the saturated explicit law. The default covers the worst count found by sampling
    (42 over 1e5 states, docs/export.md) with a margin above 2."""
    constraint_horizon: int = 8
    """Predicted outputs that carry the soft bound ``theta_max_rad`` in the QP (the first ones, at most
    Np); 0 = all Np."""

    def __post_init__(self) -> None:
        check_scalar("mpc.Ts", self.Ts, low=1e-4, high=10.0)
        check_int("mpc.Np", self.Np, low=1, high=2000)
        check_scalar("mpc.q_theta", self.q_theta, low=0.0, high=1e30)  # per (1 mrad)²: a µrad plant needs 1e6+
        check_scalar("mpc.r_torque", self.r_torque, low=1e-30, high=1e30)  # per (100 N·m)²: a 1 mN·m rig, 1e10
        check_scalar("mpc.terminal_weight", self.terminal_weight, low=0.0, high=1e6)
        check_scalar("mpc.theta_max_rad", self.theta_max_rad, low=1e-6, high=10.0)
        check_scalar("mpc.slack_penalty", self.slack_penalty, low=1e-6, high=1e10)
        check_choice("mpc.qp_backend", self.qp_backend, names(QP_BACKENDS))
        check_choice("mpc.cvxpy_solver", self.cvxpy_solver, names(CVXPY_SOLVERS))
        for i, b in enumerate(self.blocks):
            check_int(f"mpc.blocks[{i}]", b, low=1, high=2000)
        check_int("mpc.constraint_horizon", self.constraint_horizon, low=0, high=2000)
        check_int("mpc.qp_iter_cap", self.qp_iter_cap, low=1, high=1_000_000)

    @property
    def horizon_blocks(self) -> tuple[int, ...]:
        """The block lengths over the horizon: ``blocks`` cut at Np, the last one stretched to Np; () = none."""
        out: list[int] = []
        for b in self.blocks:
            if sum(out) >= self.Np:
                break
            out.append(b)
        if out:
            out[-1] += self.Np - sum(out)
        return tuple(out)

    @property
    def n_moves(self) -> int:
        """Free moves of the MPC (decision variables of the QP): one per block, or Np without blocking."""
        return len(self.horizon_blocks) or self.Np

    @property
    def n_constrained(self) -> int:
        """Predicted outputs with the soft bound: ``min(constraint_horizon, Np)``, or Np when 0."""
        return min(self.constraint_horizon, self.Np) or self.Np


@dataclass(frozen=True)
class PIDSettings:
    """The paper's baseline PID on the filtered roll angle."""

    Ts: float = 0.1
    """Sample time, s (10 Hz)."""
    Kp: float = 3200.0
    """Proportional gain, N·m/rad."""
    Ki: float = 1200.0
    """Integral gain, N·m/(rad·s)."""
    Kd: float = 700.0
    """Derivative gain, N·m·s/rad."""
    filter_tau_s: float = 0.2
    """Time constant of the first-order low-pass on the measured angle, s (0 = off)."""

    def __post_init__(self) -> None:
        check_scalar("pid.Ts", self.Ts, low=1e-4, high=10.0)
        for name in ("Kp", "Ki", "Kd"):
            check_scalar(f"pid.{name}", getattr(self, name), low=0.0, high=1e9)
        check_scalar("pid.filter_tau_s", self.filter_tau_s, low=0.0, high=1e4)


@dataclass(frozen=True)
class SafetySettings:
    """Sensor-fault handling shared by every controller, Python and C alike (docs/safety.md).

    A roll reading is *rejected* when it is not finite, when ``|y| >= theta_bound_rad``, when it
    repeats the previous reading bit for bit ``stale_samples`` times (0 = off; −1, the default: the
    run length derived from ``[noise] imu_sigma_deg`` and ``reading_quantum_rad``, docs/safety.md), or when its
    innovation ``|y − ŷ|`` exceeds the gate while fewer than ``reacquire_samples`` readings in a
    row were rejected. A rejected sample is not used: the estimator predicts without its
    measurement update. A run of rejections lasting ``failure_after_s`` is a declared sensor
    failure: the command then ramps to zero at ``tau_max / failure_ramp_s`` until a reading is
    accepted again.
    """

    theta_bound_rad: float = 1.5707963267948966
    """Physical bound on the roll reading, rad (π/2: beyond it the wing would be on its side)."""
    innovation_gate_sigma: float = 25.0
    """Innovation gate in units of the IMU noise σ of ``[noise]`` (0 = no innovation gate)."""
    innovation_gate_floor_rad: float = 0.02
    """Smallest innovation gate, rad (for a noise-free or very quiet sensor)."""
    reacquire_samples: int = 5
    """After this many rejected readings in a row the innovation gate opens for the next reading."""
    stale_samples: int = -1
    """A reading equal to the previous one this many times in a row is rejected (0 = off; −1 = derived:
    :func:`cwstab.safety.stale_run_length` of the IMU σ and ``reading_quantum_rad``)."""
    reading_quantum_rad: float = 1.7453292519943295e-4
    """Resolution of the roll reading, rad (0.01°: the bundled logs' ``roll_deg`` resolution); only the
    derived ``stale_samples`` uses it."""
    failure_after_s: float = 2.0
    """A run of rejected readings this long is a declared sensor failure, s."""
    failure_ramp_s: float = 5.0
    """During a declared failure the command ramps to zero at τmax per this many seconds."""

    def __post_init__(self) -> None:
        check_scalar("safety.theta_bound_rad", self.theta_bound_rad, low=0.0, low_open=True, high=10.0)
        check_scalar("safety.innovation_gate_sigma", self.innovation_gate_sigma, low=0.0, high=1e6)
        check_scalar("safety.innovation_gate_floor_rad", self.innovation_gate_floor_rad, low=0.0, high=10.0)
        check_int("safety.reacquire_samples", self.reacquire_samples, low=1, high=1_000_000)
        check_int("safety.stale_samples", self.stale_samples, low=-1, high=1_000_000)
        check_scalar("safety.reading_quantum_rad", self.reading_quantum_rad, low=0.0, low_open=True, high=1.0)
        check_scalar("safety.failure_after_s", self.failure_after_s, low=0.0, low_open=True, high=1e6)
        check_scalar("safety.failure_ramp_s", self.failure_ramp_s, low=0.0, low_open=True, high=1e6)

    def gate_rad(self, imu_sigma_rad: float) -> float:
        """The innovation gate for an IMU noise σ (rad); 0 means no innovation gate."""
        if self.innovation_gate_sigma == 0.0:
            return 0.0
        return max(self.innovation_gate_sigma * imu_sigma_rad, self.innovation_gate_floor_rad)
