"""The IMU estimator's design: the wind-augmented model at the IMU rate with a gyro-bias state per gyro, every
configured channel as a measurement row, and the steady-state Kalman predictor gain of every channel subset.

The fast model (sample time ``Ts_f = Ts / r``, r the IMUs' samples per control period) on
``x = (θ, θ', wind states, b_1 … b_g)`` (rad, rad/s, N·m[, N·m/s], rad/s)::

    x(j+1) = A_f x(j) + B0_f τm(j − kd_f) + B1_f τm(j − kd_f − 1) + w(j)
    y_c(j) = C_c x(j) + v_c(j)      angle channel: C_c = e_θ;  rate channel: C_c = e_θ' + e_b(its IMU)

with the command held over each control period (``τm`` at fast index j is the command of control sample
``⌊j/r⌋``), ``kd_f``/``B0_f``/``B1_f`` the exact ZOH split of the delay at ``Ts_f``
(:meth:`cwstab.model.RollModel.discretize`) and the wind rows of the configured structure at ``Ts_f``.

Noise, in one scale: ``κ = observer.R / σ_ref²`` (σ_ref the control IMU's angle σ) turns the sensors' true
variances into the filter's, ``R = κ·diag(σ_c²)`` (so observer.R keeps its meaning: the reference angle's R);
the process noise is ``observer.Q`` per control period, ``Q_f = Q·Ts_f/Ts`` per fast sample (a random walk's
variance grows with time); a bias state's is ``κ·max(w²·Ts_f, σ_rate²·(Ts_f/T_b)²)`` — the gyro's random walk
w, floored so the steady-state filter keeps tracking a bias with time constant about ``T_b = observer.bias_tau_s``
(without a floor a steady-state gain on a constant bias is zero: the bias would never be learnt).

With one angle channel at the control rate this is today's Kalman design exactly (tests/test_imu_estimator.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import scipy.linalg

from cwstab.config import Settings
from cwstab.config.sensors import ResolvedImu, resolved_imus
from cwstab.errors import DesignError
from cwstab.estimators.gains import ObserverDesign
from cwstab.estimators.imu.isolation import IsolationParams, isolation_params
from cwstab.estimators.registry import structure
from cwstab.model import AugmentedModel, DiscreteRollModel, RollModel
from cwstab.safety import STALE_FALSE_REJECT, STALE_MAX_SAMPLES, GateParams, stale_run_length
from cwstab.validate import FloatArray


@dataclass(frozen=True)
class Channel:
    """One measured channel: ``imu<i>.angle`` (rad) or ``imu<i>.rate`` (rad/s) with its per-sample σ."""

    imu: int
    kind: str
    sigma: float
    quant: float = 0.0

    @property
    def name(self) -> str:
        """``imu0.angle`` ..."""
        return f"imu{self.imu}.{self.kind}"


@dataclass(frozen=True, eq=False)
class ImuEstimatorDesign:
    """Everything the IMU estimator runs on (module docstring).

    Attributes
    ----------
    dm : DiscreteRollModel
        The model at the control sample time (the law's buffer length and the review's plant).
    dm_fast : DiscreteRollModel
        The model at the IMU sample time ``Ts/ratio``.
    aug : AugmentedModel
        The fast augmented model; ``aug.C`` has one row per channel.
    n_wind : int
        States of the wind structure's augmented model (3 constant, 4 ramp); the bias states follow.
    channels : tuple of Channel
        The measured channels, in the order of ``aug.C``'s rows and of a reading block's columns.
    ratio : int
        IMU samples per control period.
    gains : dict
        Steady-state predictor gain ``(n, m_s)`` per channel subset (a tuple of channel indices); a subset
        whose filter Riccati equation has no stabilising solution is absent (no measurement update).
    observer : ObserverDesign
        The gain with every channel (its ``L`` is ``(n, m)``) and its error eigenvalues, at the fast rate.
    Q, R : array
        The filter's process (per fast sample) and measurement covariances.
    wind_alpha : float
        The fed-forward wind estimate's low-pass coefficient per control sample.
    gates : tuple of GateParams
        One gate per channel, at the fast sample time (a rate channel: no innovation gate, its bound per s).
    gate : GateParams
        The command guard's numbers at the control sample time.
    isolation : IsolationParams or None
        The cross-IMU consistency check (:mod:`cwstab.estimators.imu.isolation`); None unless two IMUs measure
        a common channel kind.
    """

    dm: DiscreteRollModel
    dm_fast: DiscreteRollModel
    aug: AugmentedModel
    n_wind: int
    channels: tuple[Channel, ...]
    ratio: int
    gains: dict[tuple[int, ...], FloatArray]
    observer: ObserverDesign
    Q: FloatArray
    R: FloatArray
    wind_alpha: float
    gates: tuple[GateParams, ...]
    gate: GateParams
    isolation: IsolationParams | None = None

    @property
    def Ts(self) -> float:
        """Control sample time, s."""
        return self.dm.Ts

    @property
    def Ts_fast(self) -> float:
        """IMU sample time, s."""
        return self.dm_fast.Ts

    @property
    def channel_names(self) -> tuple[str, ...]:
        """``imu0.angle`` ... in block-column order."""
        return tuple(c.name for c in self.channels)


def used_imus(settings: Settings, Ts: float) -> tuple[ResolvedImu, ...]:
    """The IMUs the estimator reads (every configured one); they must share one sample rate."""
    imus = resolved_imus(settings.sensors, Ts, settings.noise.imu_sigma_deg)
    ratios = {m.ratio for m in imus}
    if len(ratios) > 1:
        raise DesignError(
            "sensors.imu: observer.sensors = 'all' runs one filter at one IMU rate; the IMUs sample at "
            f"{', '.join(f'{m.rate_hz:g}' for m in imus)} Hz (give them one rate_hz)"
        )
    for m in imus:
        if m.latency_s > 0.0:
            raise DesignError(
                f"sensors.imu[{m.index}].latency_s: observer.sensors = 'all' does not model a sensor latency yet "
                "(expected 0)"
            )
    return imus


def channels_of(imus: tuple[ResolvedImu, ...]) -> tuple[Channel, ...]:
    """Every channel of ``imus``, IMU by IMU, angle before rate."""
    out = []
    for m in imus:
        for kind in ("angle", "rate"):
            if kind in m.channels:
                angle = kind == "angle"
                out.append(
                    Channel(
                        m.index,
                        kind,
                        m.angle_sigma if angle else m.rate_sigma,
                        m.angle_quant if angle else m.rate_quant,
                    )
                )
    return tuple(out)


def _augment(
    dm_fast: DiscreteRollModel, settings: Settings, channels: tuple[Channel, ...]
) -> tuple[AugmentedModel, int]:
    base = structure(settings.observer.disturbance).augment(dm_fast, settings.observer)
    n_w = base.n
    gyros = sorted({c.imu for c in channels if c.kind == "rate"})
    n = n_w + len(gyros)
    A = np.eye(n)
    A[:n_w, :n_w] = base.A
    pad = np.zeros(len(gyros))
    C = np.zeros((len(channels), n))
    for i, c in enumerate(channels):
        if c.kind == "angle":
            C[i, 0] = 1.0
        else:
            C[i, 1] = 1.0
            C[i, n_w + gyros.index(c.imu)] = 1.0
    return AugmentedModel(A, np.r_[base.B0, pad], np.r_[base.B1, pad], C), n_w


def predictor_gain(aug: AugmentedModel, Q: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """``(L, P)`` of the steady-state Kalman predictor ``L = A P Cᵀ (C P Cᵀ + R)⁻¹``; None without a stabilising P."""
    A, C = aug.A, aug.C
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(P)):
        return None
    S = C @ P @ C.T + R
    L = np.linalg.solve(S.T, (A @ P @ C.T).T).T
    if np.max(np.abs(np.linalg.eigvals(A - L @ C))) >= 1.0 - 1e-12:
        return None
    return np.asarray(L, dtype=float), np.asarray(P, dtype=float)


def _subset_gain(aug: AugmentedModel, n_w: int, Q: FloatArray, R: FloatArray, idx: list[int]) -> FloatArray | None:
    """The predictor gain when only channels ``idx`` are accepted: designed on the states they see.

    A gyro whose rate channel is not in the subset leaves its bias unobservable: the gain is designed without
    that bias state (held, its rows of L zero), so e.g. the angle alone gives today's angle observer.
    """
    C = aug.C[idx]
    keep = list(range(n_w)) + [i for i in range(n_w, aug.n) if np.any(C[:, i] != 0.0)]
    sub = AugmentedModel(aug.A[np.ix_(keep, keep)], aug.B0[keep], aug.B1[keep], C[:, keep])
    got = predictor_gain(sub, Q[np.ix_(keep, keep)], R[np.ix_(idx, idx)])
    if got is None:
        return None
    L = np.zeros((aug.n, len(idx)))
    L[keep] = got[0]
    return L


def _stale(sigma: float, quantum: float) -> int:
    """:func:`cwstab.safety.stale_run_length`, with its sum over bins replaced by the integral when σ ≫ q.

    For ``σ/q > 1e3`` the bins are too many to sum (that function is O(σ/q)); then ``Σ_j P_j^(k+1)`` is
    ``(q/(σ√(2π)))^k / √(k+1)`` to within 1e-3 relative (a Riemann sum of the Gaussian density's power).
    """
    if not (sigma > 0.0 and quantum > 0.0) or sigma <= 1e3 * quantum:
        return stale_run_length(sigma, quantum)
    for k in range(1, STALE_MAX_SAMPLES + 1):
        if (quantum / (sigma * math.sqrt(2.0 * math.pi))) ** k / math.sqrt(k + 1.0) <= STALE_FALSE_REJECT:
            return k
    return 0


def design_imu_estimator(model: RollModel, settings: Settings, Ts: float) -> ImuEstimatorDesign:
    """The IMU estimator of ``settings`` (``[observer] sensors = "all"``) for ``model`` at control time ``Ts`` (s).

    Raises
    ------
    DesignError
        Not the Kalman method, IMUs at different rates, a latency, or no stabilising filter with every channel.
    """
    obs = settings.observer
    if obs.method != "kalman":
        raise DesignError(
            "observer.method: observer.sensors = 'all' needs 'kalman' (a gain on several channels is not fixed by "
            f"its poles), got {obs.method!r}"
        )
    imus = used_imus(settings, Ts)
    ratio = imus[0].ratio
    Ts_f = Ts / ratio
    dm = model.discretize(Ts)
    dm_fast = model.discretize(Ts_f)
    channels = channels_of(imus)
    aug, n_w = _augment(dm_fast, settings, channels)
    # the reference scale: observer.R is the R of the control IMU's angle (today's single reading)
    ref = next(c for c in channels if c.kind == "angle")
    kappa = obs.R / ref.sigma**2
    R = kappa * np.diag([c.sigma**2 for c in channels])
    Qw = np.diag(np.asarray(obs.Q, dtype=float)) * (Ts_f / Ts) if np.ndim(obs.Q) == 1 else None
    if Qw is None or Qw.shape[0] != n_w:
        raise DesignError(f"observer.Q: expected {n_w} values, one per observer state, got {np.size(obs.Q)}")
    tau_b = obs.bias_tau_s if obs.bias_tau_s > 0.0 else 100.0 * Ts
    qb = []
    for m in imus:
        if "rate" in m.channels:
            qb.append(kappa * max(m.bias_walk**2 * Ts_f, m.rate_sigma**2 * (Ts_f / tau_b) ** 2))
    Q = scipy.linalg.block_diag(Qw, np.diag(qb)) if qb else Qw
    full = predictor_gain(aug, Q, R)
    if full is None:
        raise DesignError(
            "observer: the IMU filter's Riccati equation has no stabilising solution with every channel "
            "(is the angle measured? check observer.Q, observer.R and the sensors' σ)"
        )
    L, P = full
    gains: dict[tuple[int, ...], FloatArray] = {tuple(range(len(channels))): L}
    for size in range(1, len(channels)):
        for sub in combinations(range(len(channels)), size):
            got = _subset_gain(aug, n_w, Q, R, list(sub))
            if got is not None:
                gains[sub] = got
    eig = np.sort_complex(np.linalg.eigvals(aug.A - L @ aug.C))
    tf = obs.wind_filter_tau_s
    safety, tau_max = settings.safety, settings.wing.tau_max_Nm
    gates = []
    for c in channels:
        g = GateParams.from_settings(dataclasses.replace(safety, stale_samples=0), c.sigma, Ts_f, tau_max)
        # the stale rule of the channel's σ and step (a gyro without its own: the angle's taken as rad/s,
        # 0.01 °/s, a typical LSB), unless the config fixes it
        q = c.quant if c.quant > 0 else safety.reading_quantum_rad
        stale = int(safety.stale_samples) if safety.stale_samples >= 0 else _stale(c.sigma, q)
        if c.kind == "rate":  # no innovation gate (a wind step's acceleration is not predicted), bound per s
            g = dataclasses.replace(g, theta_bound=g.theta_bound / Ts, gate=0.0)
        gates.append(dataclasses.replace(g, stale=stale))
    gyros = sorted({c.imu for c in channels if c.kind == "rate"})
    bias_var = {
        i: float(P[n_w + gyros.index(c.imu), n_w + gyros.index(c.imu)]) / kappa
        for i, c in enumerate(channels)
        if c.kind == "rate"
    }
    iso = isolation_params(tuple((c.imu, c.kind, c.sigma, c.quant) for c in channels), bias_var, Ts_f)
    return ImuEstimatorDesign(
        dm=dm,
        dm_fast=dm_fast,
        aug=aug,
        n_wind=n_w,
        channels=channels,
        ratio=ratio,
        gains=gains,
        observer=ObserverDesign(L=L, method="kalman", error_eigenvalues=eig, P=P),
        Q=Q,
        R=R,
        wind_alpha=Ts / (tf + Ts) if tf > 0 else 1.0,
        gates=tuple(gates),
        gate=GateParams.from_settings(safety, ref.sigma, Ts, tau_max),
        isolation=iso,
    )


__all__ = ["Channel", "ImuEstimatorDesign", "channels_of", "design_imu_estimator", "predictor_gain"]
