"""Settings: frozen dataclasses with documented defaults, loadable from a TOML file.

Precedence is CLI option > config file > the defaults here. A config file has one table per
settings class (``[wing]``, ``[noise]``, ``[observer]``, ``[mpc]``, ``[pid]``, ``[wind]``, ``[sim]``,
``[motors]``, ``[safety]``, ``[sweep]``, ``[tune]``) plus ``[scenarios.NAME]`` tables that add or replace
scenarios; an unknown table or key is an error that names it (a ``[model]`` table is skipped: it is read by
``--plant-model``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from cwstab.errors import ConfigError
from cwstab.registry import CVXPY_SOLVERS, DISTURBANCE_MODELS, OBSERVERS, PLANTS, QP_BACKENDS, names
from cwstab.units import KMH_MS, lb_torque
from cwstab.validate import check_choice, check_int, check_scalar


@dataclass(frozen=True)
class WingSettings:
    """The wing and its actuators."""

    span_m: float = 11.0
    """Wing span d, m; the wingtip displacement is θ·d/2 and weights hang at d/2."""
    tau_max_Nm: float = 800.0
    """Motor torque limit ±τmax, N·m (the paper gives none; its motors held ≈ 600 N·m)."""

    def __post_init__(self) -> None:
        check_scalar("wing.span_m", self.span_m, low=0.0, low_open=True, high=1e4)
        check_scalar("wing.tau_max_Nm", self.tau_max_Nm, low=1e-3, high=1e38)

    @property
    def arm_m(self) -> float:
        """Moment arm of a wingtip weight, m (d/2)."""
        return self.span_m / 2.0


@dataclass(frozen=True)
class NoiseSettings:
    """IMU measurement noise on θ."""

    imu_sigma_deg: float = 0.1
    """Standard deviation of white noise on the measured roll angle, degrees."""
    seed: int = 0
    """Seed of the noise generator (runs are reproducible)."""

    def __post_init__(self) -> None:
        check_scalar("noise.imu_sigma_deg", self.imu_sigma_deg, low=0.0, high=90.0)
        check_int("noise.seed", self.seed, low=0, high=2**63 - 1)


@dataclass(frozen=True)
class ObserverSettings:
    """The wind-torque observer on x_a = (θ, θ', τw) or, with the ramp model, (θ, θ', τw, ṙ)."""

    method: str = "place"
    """``"place"`` (pole placement) or ``"kalman"`` (steady-state Kalman gain from the DARE)."""
    poles: tuple[complex, ...] = (0.65, 0.7, 0.75)
    """Observer error eigenvalues for ``method = "place"`` (inside the unit disc), one per observer state:
    3 with ``disturbance = "constant"``, 4 with ``"ramp"``."""
    Q: tuple[float, ...] = (1e-4, 0.15, 3e8)
    """Kalman process-noise covariance diagonal, units (rad², (rad/s)², (N·m)²[, (N·m/s)²]); one per observer state."""
    R: float = 0.01
    """Kalman measurement-noise variance, rad²."""
    wind_filter_tau_s: float = 0.3
    """Time constant of the first-order low-pass on the estimated wind torque, s (0 = off)."""
    disturbance: str = "constant"
    """Wind-torque model of the observer and the MPC prediction: ``"constant"`` (the paper's) or ``"ramp"``
    (a fourth state, the torque rate ṙ, which persists with time constant ``rate_tau_s``; docs/control.md)."""
    rate_tau_s: float = 2.0
    """Persistence of the estimated torque rate (ramp model): ``ṙ(k+1) = exp(−Ts/rate_tau_s) ṙ(k)``, s."""

    def __post_init__(self) -> None:
        check_choice("observer.method", self.method, names(OBSERVERS))
        check_choice("observer.disturbance", self.disturbance, names(DISTURBANCE_MODELS))
        check_scalar("observer.rate_tau_s", self.rate_tau_s, low=1e-3, high=1e6)
        check_scalar("observer.wind_filter_tau_s", self.wind_filter_tau_s, low=0.0, high=1e4)
        for i, q in enumerate(self.Q):  # the sign is checked with the matrix (positive semidefinite)
            check_scalar(f"observer.Q[{i}]", q, low=-1e20, high=1e20)
        check_scalar("observer.R", self.R, low=1e-20, high=1e6)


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
        check_scalar("mpc.q_theta", self.q_theta, low=0.0, high=1e8)
        check_scalar("mpc.r_torque", self.r_torque, low=1e-8, high=1e8)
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
class WindSettings:
    """Wind-torque model τw = c·v·|v| (the paper's CFD model is not published)."""

    ref_speed_kmh: float = 8.0
    """Reference crosswind speed, km/h."""
    ref_weight_lb: float = 15.0
    """Wingtip weight, lb, whose torque equals the reference wind's (the paper: 15 lb ≈ 8 km/h)."""

    def __post_init__(self) -> None:
        check_scalar("wind.ref_speed_kmh", self.ref_speed_kmh, low=1e-3, high=1000.0)
        check_scalar("wind.ref_weight_lb", self.ref_weight_lb, low=1e-6, high=1e6)

    def coefficient(self, arm_m: float) -> float:
        """c in τw = c·v|v|, N·m/(m/s)²."""
        v = self.ref_speed_kmh * KMH_MS
        return lb_torque(self.ref_weight_lb, arm_m) / (v * v)


@dataclass(frozen=True)
class SimSettings:
    """Closed-loop simulation."""

    substeps: int = 20
    """Integration sub-steps per controller sample (exact ZOH within each, disturbance sampled at midpoints)."""
    plant: str = "simple"
    """``"simple"`` (the roll model with delay and saturation) or ``"motors"`` (the paper's eq. 2–5)."""

    def __post_init__(self) -> None:
        check_int("sim.substeps", self.substeps, low=1, high=10000)
        check_choice("sim.plant", self.plant, names(PLANTS))


@dataclass(frozen=True)
class MotorSettings:
    """The two wingtip motors of the full plant (``sim.plant = "motors"``; the paper's eq. 2–5).

    Identical motors, each ``J_m ω' = K_m I − b ω − b̃ ω²``, ``L I' = V − R I − K_m ω``,
    thrust ``K̃ ω²``, voltage ``V(t) = u(t − Tc)`` clipped to [0, v_max]. The defaults give a
    motor lag of ≈ 0.15–0.18 s and a maximum torque of ≈ 836 N·m (≈ 1.05 τmax) on the 11 m wing;
    see docs/simulation.md.
    """

    thrust_coeff: float = 4.0e-4
    """K̃, thrust per speed², N/(rad/s)²."""
    inertia_kgm2: float = 0.012
    """J_m, rotor + propeller inertia, kg·m²."""
    torque_constant: float = 0.08
    """K_m, torque constant = back-emf constant, N·m/A (= V·s/rad)."""
    viscous_friction: float = 2.0e-4
    """b, viscous friction, N·m·s/rad."""
    drag_coeff: float = 1.2e-5
    """b̃, propeller drag torque per speed², N·m/(rad/s)²."""
    resistance_ohm: float = 0.1
    """R, armature resistance, Ω."""
    inductance_H: float = 2.0e-4
    """L, armature inductance, H."""
    v_max: float = 56.0
    """Motor-controller voltage limit, V (commands are clipped to [0, v_max])."""
    idle_speed_rad_s: float = 100.0
    """Idle speed both motors are held at, rad/s (one-directional motors)."""
    comm_delay_s: float = 0.85
    """Tc, communication delay of the voltage commands, s (Tc + motor lag ≈ the model's Td = 1 s)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            low_open = f.name not in ("viscous_friction", "drag_coeff", "comm_delay_s")
            check_scalar(f"motors.{f.name}", getattr(self, f.name), low=0.0, low_open=low_open, high=1e6)


@dataclass(frozen=True)
class SafetySettings:
    """Sensor-fault handling shared by every controller, Python and C alike (docs/safety.md).

    A roll reading is *rejected* when it is not finite, when ``|y| > theta_bound_rad``, when it
    repeats the previous reading bit for bit ``stale_samples`` times (0 = off), or when its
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
    stale_samples: int = 0
    """A reading equal to the previous one this many times in a row is rejected (0 = off)."""
    failure_after_s: float = 2.0
    """A run of rejected readings this long is a declared sensor failure, s."""
    failure_ramp_s: float = 5.0
    """During a declared failure the command ramps to zero at τmax per this many seconds."""

    def __post_init__(self) -> None:
        check_scalar("safety.theta_bound_rad", self.theta_bound_rad, low=0.0, low_open=True, high=10.0)
        check_scalar("safety.innovation_gate_sigma", self.innovation_gate_sigma, low=0.0, high=1e6)
        check_scalar("safety.innovation_gate_floor_rad", self.innovation_gate_floor_rad, low=0.0, high=10.0)
        check_int("safety.reacquire_samples", self.reacquire_samples, low=1, high=1_000_000)
        check_int("safety.stale_samples", self.stale_samples, low=0, high=1_000_000)
        check_scalar("safety.failure_after_s", self.failure_after_s, low=0.0, low_open=True, high=1e6)
        check_scalar("safety.failure_ramp_s", self.failure_ramp_s, low=0.0, low_open=True, high=1e6)

    def gate_rad(self, imu_sigma_rad: float) -> float:
        """The innovation gate for an IMU noise σ (rad); 0 means no innovation gate."""
        if self.innovation_gate_sigma == 0.0:
            return 0.0
        return max(self.innovation_gate_sigma * imu_sigma_rad, self.innovation_gate_floor_rad)


@dataclass(frozen=True)
class SweepSettings:
    """Monte Carlo sweep of ``cwstab sweep`` (docs/sweep.md).

    A parameter distribution is a string: ``"normal(mean, std)"``, ``"uniform(low, high)"`` or
    ``"lognormal(median, sigma_ln)"`` in SI units; ``""`` takes the parameter from ``source``.
    """

    samples: int = 1000
    """Number of sampled plants (each with its own noise and turbulence seed)."""
    seed: int = 0
    """Seed of the ensemble: the parameter draws and every per-sample seed derive from it."""
    source: str = "covariance"
    """``"covariance"`` (model.toml's [covariance], else a diagonal from [stderr]), ``"nominal"`` (no spread)."""
    J: str = ""
    """Distribution of J, kg·m² (overrides the source for J)."""
    K: str = ""
    """Distribution of K, N·m/rad."""
    B: str = ""
    """Distribution of B, N·m·s/rad."""
    Td: str = ""
    """Distribution of Td, s."""
    scenarios: tuple[str, ...] = ("step_15lb", "step_30lb", "turbulence")
    """Scenarios of the sweep; ``turbulence`` is the default Dryden scenario unless the config defines it."""
    controllers: tuple[str, ...] = ("pid", "mpc_unconstrained", "mpc_constrained")
    """Controllers of the sweep."""
    motor_spread: float = 0.0
    """Motors plant: relative (log-normal σ) spread of every [motors] parameter, per sample."""
    chunk_size: int = 250
    """Samples per task (the unit of work and of retry on a cluster)."""
    scheduler: str = ""
    """Dask scheduler address (``tcp://host:port``); empty = local."""
    workers: int = 0
    """Local worker processes (0 = the CPUs this process may use; 1 = in this process, no Dask)."""

    def __post_init__(self) -> None:
        check_int("sweep.samples", self.samples, low=1, high=10_000_000)
        check_int("sweep.seed", self.seed, low=0, high=2**53)
        check_choice("sweep.source", self.source, ("covariance", "nominal"))
        check_scalar("sweep.motor_spread", self.motor_spread, low=0.0, high=1.0)
        check_int("sweep.chunk_size", self.chunk_size, low=1, high=1_000_000)
        check_int("sweep.workers", self.workers, low=0, high=1024)


@dataclass(frozen=True)
class TuneSettings:
    """``cwstab tune``: search ranges, objectives and the robustness it must keep (docs/tune.md).

    A range ``[low, high]`` is searched (log scale for the weights and the Kalman covariances); one value
    fixes the parameter; an empty list leaves it at the design settings' value.
    """

    Np: tuple[float, ...] = (5.0, 60.0)
    """MPC horizon range, samples."""
    q_theta: tuple[float, ...] = (0.01, 10.0)
    """Output weight range, per (1 mrad)² (log)."""
    r_torque: tuple[float, ...] = (0.1, 30.0)
    """Input weight range, per (100 N·m)² (log)."""
    terminal_weight: tuple[float, ...] = (1.0, 1000.0)
    """Terminal multiplier range (log)."""
    observer: str = "place"
    """Observer structures searched: ``"place"``, ``"kalman"`` or ``"both"``."""
    poles: tuple[float, ...] = (0.3, 0.95)
    """Range of each of the three real observer poles (pole placement)."""
    kalman_q_tau: tuple[float, ...] = (1e4, 1e10)
    """Range of the Kalman process noise on τw, (N·m)² (log; Q on θ, θ' stays at [observer] Q)."""
    kalman_r: tuple[float, ...] = (1e-7, 1e-2)
    """Range of the Kalman measurement-noise variance, rad² (log)."""
    wind_filter_tau_s: tuple[float, ...] = (0.0, 1.0)
    """Range of the wind-estimate low-pass time constant, s."""
    disturbance: str = "constant"
    """Wind models searched: ``"constant"`` (the paper's), ``"ramp"`` or ``"both"`` (a categorical choice)."""
    rate_tau_s: tuple[float, ...] = (0.1, 10.0)
    """Range of the ramp model's rate persistence ``[observer] rate_tau_s``, s (log)."""
    kalman_q_rate: tuple[float, ...] = (1e2, 1e8)
    """Range of the Kalman process noise on the torque rate (ramp model), (N·m/s)² (log)."""
    scenarios: tuple[str, ...] = ()
    """Scenarios of the worst-case settling objective (empty: every built-in and config scenario)."""
    noise_seeds: int = 1
    """IMU-noise realisations each scenario is scored on (seeds ``[noise] seed`` + 0, 1, …); the objective is
    the worst over them, so a design is not chosen for one lucky noise sequence."""
    grid_rel: float = 0.10
    """Least half-width of the robustness grid on J, K, B, relative (widened to the model's 99 % interval)."""
    grid_td_samples: float = 1.0
    """Least half-width of the grid on Td, samples (widened to the model's 99 % interval)."""
    grid_points: int = 5
    """Grid points per axis (J, K, B and Td)."""
    ensemble_samples: int = 500
    """Plants × noise seeds of the ensemble constraint, drawn uniformly over the grid's box (0 = off)."""
    ensemble_scenario: str = "step_15lb"
    """Scenario the ensemble runs."""
    max_not_settled: float = 0.005
    """Largest fraction of the ensemble allowed not to settle."""
    seed: int = 0
    """Seed of the sampler and of the ensemble."""
    sampler: str = "tpe"
    """``"tpe"`` (multivariate TPE with constraints) or ``"nsga2"``."""
    chatter_factor: float = 1.5
    """The chosen design's chatter may be at most this multiple of the default design's."""

    def __post_init__(self) -> None:
        check_choice("tune.observer", self.observer, ("place", "kalman", "both"))
        check_choice("tune.sampler", self.sampler, ("tpe", "nsga2"))
        check_choice("tune.disturbance", self.disturbance, (*names(DISTURBANCE_MODELS), "both"))
        check_scalar("tune.grid_rel", self.grid_rel, low=0.0, high=0.9)
        check_scalar("tune.grid_td_samples", self.grid_td_samples, low=0.0, high=20.0)
        check_int("tune.grid_points", self.grid_points, low=1, high=15)
        check_int("tune.noise_seeds", self.noise_seeds, low=1, high=100)
        check_int("tune.ensemble_samples", self.ensemble_samples, low=0, high=10_000_000)
        check_scalar("tune.max_not_settled", self.max_not_settled, low=0.0, high=1.0)
        check_int("tune.seed", self.seed, low=0, high=2**32 - 1)
        check_scalar("tune.chatter_factor", self.chatter_factor, low=0.0, low_open=True)


@dataclass(frozen=True)
class Settings:
    """All settings of one cwstab run."""

    wing: WingSettings = field(default_factory=WingSettings)
    noise: NoiseSettings = field(default_factory=NoiseSettings)
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    mpc: MPCSettings = field(default_factory=MPCSettings)
    pid: PIDSettings = field(default_factory=PIDSettings)
    wind: WindSettings = field(default_factory=WindSettings)
    sim: SimSettings = field(default_factory=SimSettings)
    motors: MotorSettings = field(default_factory=MotorSettings)
    safety: SafetySettings = field(default_factory=SafetySettings)
    sweep: SweepSettings = field(default_factory=SweepSettings)
    tune: TuneSettings = field(default_factory=TuneSettings)
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Extra or replaced scenarios, ``name -> description table`` (see cwstab.simulate.scenarios)."""

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON/TOML-serialisable; complex poles as [re, im])."""
        out: dict[str, Any] = _jsonable(dataclasses.asdict(self))
        return out

    def digest(self) -> str:
        """Short SHA-256 of the settings' canonical JSON (identifies a design's settings).

        ``[sweep]`` is left out: it says how to sample plants, not what is designed or simulated.
        """
        body = {k: v for k, v in self.to_dict().items() if k != "sweep"}
        blob = json.dumps(body, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


_SECTIONS = {f.name: f for f in fields(Settings) if f.name != "scenarios"}
T = TypeVar("T")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, complex):
        return obj.real if obj.imag == 0 else [obj.real, obj.imag]
    return obj


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Convert a TOML value to the field's declared type, or raise ConfigError naming it."""
    origin = typing.get_origin(hint)
    if hint is float:
        return check_scalar(name, value)
    if hint is int:
        return check_int(name, value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        (inner, _ellipsis) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, inner) for i, v in enumerate(value))
    if hint is complex:
        if isinstance(value, list) and len(value) == 2:
            return complex(check_scalar(f"{name}.re", value[0]), check_scalar(f"{name}.im", value[1]))
        return complex(check_scalar(name, value))
    if isinstance(hint, types.UnionType):  # pragma: no cover - no such field yet
        raise ConfigError(f"{name}: unsupported type")
    raise ConfigError(f"{name}: unsupported setting type {hint!r}")  # pragma: no cover


def section_from_mapping(cls: type[T], data: dict[str, Any], prefix: str) -> T:
    """Build settings dataclass ``cls`` from a mapping, rejecting unknown keys by name."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in known:
            raise ConfigError(f"{prefix}.{key}: unknown setting (expected one of {', '.join(sorted(known))})")
    kwargs = {k: _coerce(f"{prefix}.{k}", v, hints[k]) for k, v in data.items()}
    return cls(**kwargs)


def settings_from_mapping(doc: dict[str, Any]) -> Settings:
    """Build :class:`Settings` from a parsed TOML document."""
    parts: dict[str, Any] = {}
    for key, value in doc.items():
        if key == "model":  # a rerun file of `cwstab sweep` is also a --plant-model file (read there)
            continue
        if key == "scenarios":
            if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
                raise ConfigError("scenarios: expected [scenarios.NAME] tables")
            parts["scenarios"] = dict(value)
            continue
        if key not in _SECTIONS:
            raise ConfigError(f"[{key}]: unknown section (expected {', '.join(sorted([*_SECTIONS, 'scenarios']))})")
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a [{key}] table")
        cls = typing.get_type_hints(Settings)[key]
        parts[key] = section_from_mapping(cls, value, key)
    return Settings(**parts)


def load_settings(path: Path | str | None) -> Settings:
    """Load settings from a TOML file (``None`` gives the defaults); errors name the file and key."""
    if path is None:
        return Settings()
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: not a valid TOML file ({exc})") from None
    try:
        return settings_from_mapping(doc)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
