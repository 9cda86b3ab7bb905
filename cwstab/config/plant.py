"""The settings of the wing, its sensor, the wind model and the simulated plant.

``[wing]`` (span, τmax), ``[noise]`` (the IMU's σ and seed), ``[wind]`` (τw = c·v|v|), ``[sim]`` (plant kind,
substeps) and ``[motors]`` (the motor plant's parameters): frozen dataclasses with documented defaults, each
field checked in ``__post_init__`` (the error names the key). Re-exported by :mod:`cwstab.config`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from cwstab.registry import PLANTS, names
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
        check_scalar("wing.tau_max_Nm", self.tau_max_Nm, low=1e-9, high=1e38)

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
