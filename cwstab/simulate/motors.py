"""The full plant: the roll dynamics driven by the paper's two wingtip motors (its eq. 2–5).

State z = (θ, θ', ω1, I1, ω2, I2). Each one-directional motor i obeys
``J_m ω_i' = K_m I_i − b ω_i − b̃ ω_i²`` and ``L I_i' = V_i − R I_i − K_m ω_i`` with
``V_i(t) = u_i(t − Tc)`` (communication delay), thrust ``F_i = K̃ ω_i²``, and the roll torque is
``τm = (F2 − F1)·d/2``, so ``J θ'' = −K θ − B θ' + τm + τw``. The plant's J, K, B come from a
:class:`~cwstab.model.RollModel`; its delay ``Td`` is *not* used: the delay now comes from Tc
and the motor dynamics, which the controllers were not designed on.

The microcontroller maps the torque command to voltages algebraically (steady-state inversion,
:meth:`MotorPlant.voltages`): the motor on the side that must push gets the thrust
``F_idle + |τ|/(d/2)``, the other stays at idle thrust, each thrust → speed ``sqrt(F/K̃)`` → steady
voltage ``R (b ω + b̃ ω²)/K_m + K_m ω``, clipped to [0, v_max]. A held command therefore gives
exactly the commanded torque once the motors settle.

Integration: the linear part (roll, armature, viscous friction) is exact; the two quadratic
terms (propeller drag and thrust) go through a second-order exponential Runge–Kutta step
(ETD2RK, Cox & Matthews 2002) on ``substeps`` sub-steps per sample, the one containing the
command switch at the fractional part of Tc split in two. The stiff armature pole (R/L) is
handled exactly, so the step is set by the ~0.15 s motor lag, not by the electrics.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from cwstab.config import MotorSettings
from cwstab.model import RollModel
from cwstab.simulate.plant import ImuNoise, TorqueFn, delay_split, split_interval
from cwstab.validate import FloatArray, check_int, check_scalar


def motor_steady_voltage(m: MotorSettings, omega: FloatArray | float) -> FloatArray:
    """Voltage that holds a motor at speed ``omega`` (rad/s) in steady state, V."""
    w = np.asarray(omega, dtype=float)
    current = (m.viscous_friction * w + m.drag_coeff * w * w) / m.torque_constant
    return np.asarray(m.resistance_ohm * current + m.torque_constant * w, dtype=float)


def motor_steady_speed(m: MotorSettings, voltage: float) -> float:
    """Steady speed of a motor at constant ``voltage`` (V), rad/s (root of K_m(V − K_m ω)/R = bω + b̃ω²)."""
    a = m.drag_coeff
    b = m.viscous_friction + m.torque_constant**2 / m.resistance_ohm
    c = -m.torque_constant * voltage / m.resistance_ohm
    if a == 0.0:
        return -c / b
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)


def motor_max_torque(m: MotorSettings, arm_m: float) -> float:
    """Largest steady roll torque the pair can give (one motor at v_max, the other idle), N·m."""
    w_max = motor_steady_speed(m, m.v_max)
    return m.thrust_coeff * (w_max**2 - m.idle_speed_rad_s**2) * arm_m


def motor_time_constant(m: MotorSettings, omega: float) -> float:
    """Small-signal mechanical time constant around speed ``omega`` (electrics quasi-static), s."""
    damping = m.torque_constant**2 / m.resistance_ohm + m.viscous_friction + 2.0 * m.drag_coeff * omega
    return m.inertia_kgm2 / damping


def _etd_matrices(A: FloatArray, h: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``e^{Ah}``, ``h φ1(Ah)`` and ``h φ2(Ah)`` from one block matrix exponential."""
    n = A.shape[0]
    M = np.zeros((3 * n, 3 * n))
    M[:n, :n] = A * h
    M[:n, n : 2 * n] = np.eye(n) * h
    M[n : 2 * n, 2 * n :] = np.eye(n)
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n : 2 * n], E[:n, 2 * n :]


class MotorPlant:
    """Roll dynamics with two wingtip motors, communication delay, voltage limits and IMU noise.

    Parameters
    ----------
    model : RollModel
        Plant J, K, B (its Td is ignored: the delay is Tc plus the motor dynamics).
    Ts : float
        Controller sample time, s.
    tau_max : float
        Command limit of the microcontroller, N·m (commands are clipped to ±tau_max).
    arm_m : float
        Motor moment arm d/2, m.
    motors : MotorSettings
        Motor parameters.
    noise : ImuNoise
        Measurement noise.
    substeps : int
        Integration sub-steps per sample.
    """

    name = "motors"

    def __init__(
        self,
        model: RollModel,
        Ts: float,
        tau_max: float,
        arm_m: float,
        motors: MotorSettings,
        noise: ImuNoise,
        substeps: int = 20,
    ) -> None:
        self.model = model
        self.Ts = check_scalar("Ts", Ts, low=0.0, low_open=True)
        self.tau_max = check_scalar("wing.tau_max_Nm", tau_max, low=0.0, low_open=True)
        self.arm = check_scalar("wing.arm_m", arm_m, low=0.0, low_open=True)
        self.m = motors
        self.noise = noise
        self.kd, self.frac = delay_split(motors.comm_delay_s, self.Ts)
        lengths, before = split_interval(self.Ts, check_int("sim.substeps", substeps, low=1), self.frac)
        self.lengths = lengths
        self.before = before
        self.mid = np.cumsum(lengths) - 0.5 * lengths
        m = motors
        A = np.zeros((6, 6))
        A[0, 1] = 1.0
        A[1, 0] = -model.K / model.J
        A[1, 1] = -model.B / model.J
        for i in (2, 4):
            A[i, i] = -m.viscous_friction / m.inertia_kgm2
            A[i, i + 1] = m.torque_constant / m.inertia_kgm2
            A[i + 1, i] = -m.torque_constant / m.inductance_H
            A[i + 1, i + 1] = -m.resistance_ohm / m.inductance_H
        self.A = A
        cache: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}
        self._etd = []
        for h in lengths:
            key = round(float(h), 15)
            if key not in cache:
                cache[key] = _etd_matrices(A, float(h))
            self._etd.append(cache[key])
        self._idle_F = m.thrust_coeff * m.idle_speed_rad_s**2
        self._idle_V = float(motor_steady_voltage(m, m.idle_speed_rad_s))
        I_idle = (m.viscous_friction * m.idle_speed_rad_s + m.drag_coeff * m.idle_speed_rad_s**2) / m.torque_constant
        self._z0 = np.array([0.0, 0.0, m.idle_speed_rad_s, I_idle, m.idle_speed_rad_s, I_idle])
        self._z = self._z0.copy()
        self._w = np.zeros((0, lengths.size))
        self._noise = np.zeros(1)
        self._cmds: list[tuple[float, float]] = []
        self._k = 0
        self._applied = 0.0
        self._n = np.zeros(6)

    def voltages(self, tau_cmd: float) -> tuple[float, float]:
        """The microcontroller's algebraic map: torque command (N·m) → (V1, V2) in V."""
        tau = min(max(float(tau_cmd), -self.tau_max), self.tau_max)
        extra = abs(tau) / self.arm
        w_hi = math.sqrt((self._idle_F + extra) / self.m.thrust_coeff)
        v_hi = min(float(motor_steady_voltage(self.m, w_hi)), self.m.v_max)
        v_lo = self._idle_V
        return (v_lo, v_hi) if tau >= 0.0 else (v_hi, v_lo)

    def torque_of(self, z: FloatArray) -> float:
        """Roll torque of the motors in state ``z``, N·m: (F2 − F1)·d/2."""
        return float(self.m.thrust_coeff * (z[4] * z[4] - z[2] * z[2]) * self.arm)

    def reset(self, tau_w: TorqueFn, n_samples: int) -> float:
        """Wing at rest, motors at idle, idle commands in the delay line; measured θ(0), rad."""
        n = check_int("n_samples", n_samples, low=1)
        t_mid = (np.arange(n)[:, None] * self.Ts + self.mid[None, :]).ravel()
        self._w = np.asarray(tau_w(t_mid), dtype=float).reshape(n, self.mid.size) / self.model.J
        self._noise = self.noise.draw(n + 1)
        self._z = self._z0.copy()
        self._cmds = []
        self._k = 0
        self._applied = 0.0
        return float(self._noise[0])

    def _nonlinear(self, z: FloatArray, v1: float, v2: float, w: float) -> FloatArray:
        """Everything but the linear part: inputs, disturbance, thrust torque and propeller drag."""
        m = self.m
        n = self._n
        n[0] = 0.0
        n[1] = w + m.thrust_coeff * (z[4] * z[4] - z[2] * z[2]) * self.arm / self.model.J
        n[2] = -m.drag_coeff * z[2] * z[2] / m.inertia_kgm2
        n[3] = v1 / m.inductance_H
        n[4] = -m.drag_coeff * z[4] * z[4] / m.inertia_kgm2
        n[5] = v2 / m.inductance_H
        return n.copy()

    def _delayed(self, j: int) -> tuple[float, float]:
        return self._cmds[j] if j >= 0 else (self._idle_V, self._idle_V)

    def advance(self, tau_cmd: float) -> float:
        """One sample with torque command ``tau_cmd`` (N·m); measured θ at the next sample, rad."""
        k = self._k
        self._cmds.append(self.voltages(tau_cmd))
        new = self._delayed(k - self.kd)
        old = self._delayed(k - self.kd - 1) if self.frac > 0.0 else new
        z = self._z
        self._applied = self.torque_of(z)
        wk = self._w[k]
        for i, (E, P1, P2) in enumerate(self._etd):
            v1, v2 = old if self.before[i] else new
            n0 = self._nonlinear(z, v1, v2, wk[i])
            a = E @ z + P1 @ n0
            z = a + P2 @ (self._nonlinear(a, v1, v2, wk[i]) - n0)
        self._z = z
        self._k = k + 1
        return float(z[0] + self._noise[k + 1])

    @property
    def theta(self) -> float:
        """True roll angle now, rad."""
        return float(self._z[0])

    @property
    def state(self) -> FloatArray:
        """Full state (θ, θ', ω1, I1, ω2, I2) now (rad, rad/s, rad/s, A, rad/s, A) — a copy."""
        return self._z.copy()

    @property
    def applied(self) -> float:
        """Motor roll torque at the start of the last interval, N·m."""
        return self._applied
