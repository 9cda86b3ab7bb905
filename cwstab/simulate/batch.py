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
(The controllers below live in :mod:`cwstab.simulate.batch_controllers` and are re-exported here.)

``BatchGate(params, n)``
    :class:`cwstab.safety.SensorGate`, vectorised, same rules in the same order.
``BatchPID(settings, tau_max, gate, n)``, ``BatchMPC(design, n, constrained=False)``, ``BatchPIDFF(design, pid, n)``
    ``reset()``, ``step(y) -> tau`` on (N,) arrays; counters ``rejected``, ``failures``, ``qp_fallbacks`` (N,).
``make_batch_controller(name, design_model, settings, n)``
    ``"pid"``, ``"mpc_unconstrained"``, ``"mpc_constrained"`` (DAQP) or ``"pid_ff"``.
``simulate_batch(controller, plant, tau_w, duration_s, sigma_rad, seeds, *, edges=(), scenario="")``
    → :class:`BatchResult` (arrays (N, n) at the controller rate).
``run_batch(name, design_model, settings, plants, scenario, seeds, tau_w=None)``
    The one call: build controller and plant, simulate the scenario (``tau_w`` overrides its disturbance,
    e.g. per-sample turbulence, see :func:`cwstab.simulate.turbulence.batch_torque`).
``cwstab.metrics_batch.batch_metrics(result, spec=None) -> dict[str, ndarray]``
    Every metric of ``metrics.csv`` (plus the gate's counters and the RMS torque) per row, computed as
    :func:`cwstab.metrics.compute_metrics` does (in its own module: metrics imports the simulator).

Arrays are time-major, (n, N): axis 0 is time, axis 1 the rows. Disturbance functions (``BatchTorqueFn``)
take times (n,) or (n, N) and return τw in N·m (see its docstring): a named scenario's ``tau_w`` works unchanged.

Determinism: every per-row quantity is computed with element-wise operations only (no BLAS reductions across
rows), so a row's trajectory does not depend on N or on which rows share its chunk; the constrained MPC's
QP is solved row by row. Element-wise numpy arithmetic in the same order as the scalar code is what makes
the trajectories equal to the single-run ones to rounding.

Constrained MPC: the unconstrained optimum ``U* = K_full F`` is the QP's optimum whenever it satisfies every
input and output bound (σ = 0, no bound active; the QP is strictly convex). Rows where it does (checked
vectorised, with a 1e-9 margin) take the explicit law; only the others are solved with DAQP (one warm-started
:class:`~cwstab.controllers.qp_daqp.DaqpQP` workspace per controller), as in flight. ``qp_solves`` counts them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.simulate.batch_controllers import (
    BATCH_CONTROLLERS,
    BatchController,
    BatchGate,
    BatchMPC,
    BatchPID,
    BatchPIDFF,
    BoolArray,
    IntArray,
    make_batch_controller,
)
from cwstab.simulate.scenarios import Scenario
from cwstab.validate import FloatArray, check_int, check_scalar

__all__ = [
    "BATCH_CONTROLLERS",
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
    "make_batch_controller",
    "noise_batch",
    "run_batch",
    "simulate_batch",
]

BatchTorqueFn = Callable[[FloatArray], FloatArray]
"""τw(t), N·m, element-wise on an array of times. A function with the attribute ``per_row = True`` is a
per-row disturbance: times (n,) or (n, N) give (n, N), column i for row i."""


@dataclass(frozen=True, eq=False)
class PlantBatch:
    """Parameters of N plants (the rows of an ensemble).

    Attributes
    ----------
    J, K, B, Td : (N,) arrays
        Inertia kg·m² (> 0), stiffness N·m/rad (>= 0), damping N·m·s/rad (>= 0), input delay s (>= 0).
    """

    J: FloatArray
    K: FloatArray
    B: FloatArray
    Td: FloatArray

    def __post_init__(self) -> None:
        arrs = [np.atleast_1d(np.asarray(getattr(self, k), dtype=float)) for k in ("J", "K", "B", "Td")]
        n = arrs[0].size
        for name, a in zip(("J", "K", "B", "Td"), arrs, strict=True):
            if a.shape != (n,):
                raise ConfigError(f"plants.{name}: expected shape ({n},), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"plants.{name}: expected finite values")
            object.__setattr__(self, name, a)
        if np.any(self.J <= 0):
            raise ConfigError("plants.J: expected > 0 for every plant")
        for name in ("K", "B", "Td"):
            if np.any(getattr(self, name) < 0):
                raise ConfigError(f"plants.{name}: expected >= 0 for every plant")

    @classmethod
    def from_models(cls, models: Sequence[RollModel]) -> PlantBatch:
        """Stack RollModels (each with a delay)."""
        return cls(
            np.array([m.J for m in models]),
            np.array([m.K for m in models]),
            np.array([m.B for m in models]),
            np.array([m.delay for m in models]),
        )

    @property
    def n(self) -> int:
        """Number of plants."""
        return int(self.J.size)

    def model(self, i: int) -> RollModel:
        """Plant ``i`` as a RollModel."""
        return RollModel(float(self.J[i]), float(self.K[i]), float(self.B[i]), float(self.Td[i]))

    def take(self, rows: IntArray | slice) -> PlantBatch:
        """The plants of ``rows``."""
        return PlantBatch(self.J[rows], self.K[rows], self.B[rows], self.Td[rows])


def _expm_batch(M: FloatArray) -> FloatArray:
    """e^M for a stack of small matrices (N, m, m): Taylor series of order 18 with scaling and squaring.

    The scaling makes ``max ||M||_1 / 2^s <= 1/4``, where the truncation error of the series is below
    1e-24 relative, i.e. the result is exact to rounding (vectorised; scipy's expm loops in Python).
    """
    norm = float(np.max(np.abs(M).sum(axis=1))) if M.size else 0.0
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    A = M / (2.0**s)
    n = M.shape[-1]
    E = np.broadcast_to(np.eye(n), M.shape).copy()
    term = E.copy()
    for i in range(1, 19):
        term = (term @ A) / i
        E += term
    for _ in range(s):
        E = E @ E
    return E


def _zoh_batch(J: FloatArray, K: FloatArray, B: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-plant ``(e^{A h}, Γ(h))`` of x = (θ, θ'): (N, 2, 2) and (N, 2), from one augmented exponential."""
    n = J.size
    M = np.zeros((n, 3, 3))
    M[:, 0, 1] = 1.0
    M[:, 1, 0] = -K / J
    M[:, 1, 1] = -B / J
    M[:, 1, 2] = 1.0 / J
    E = _expm_batch(M * h[:, None, None])
    return E[:, :2, :2].copy(), E[:, :2, 2].copy()


def noise_batch(sigma_rad: float, seeds: IntArray, n: int) -> FloatArray:
    """Per-row IMU noise, (n, N) rad: column i is what ``ImuNoise(sigma, seeds[i]).draw(n)`` gives."""
    out = np.zeros((n, seeds.size))
    if sigma_rad == 0.0:
        return out
    for i, s in enumerate(seeds.tolist()):
        out[:, i] = sigma_rad * np.random.default_rng(int(s)).standard_normal(n)
    return out


class BatchSimplePlant:
    """N copies of :class:`cwstab.simulate.plant.SimplePlant`, one per row, advanced together.

    Parameters
    ----------
    plants : PlantBatch
        The plants' J, K, B, Td.
    Ts : float
        Controller sample time, s.
    tau_max : float
        Actuator limit, N·m.
    substeps : int
        Sub-steps per sample (the piece containing the fractional delay's switch is split in two).
    """

    name = "simple"

    def __init__(self, plants: PlantBatch, Ts: float, tau_max: float, substeps: int = 20) -> None:
        self.plants = plants
        self.Ts = check_scalar("Ts", Ts, low=0.0, low_open=True)
        self.tau_max = check_scalar("wing.tau_max_Nm", tau_max, low=0.0, low_open=True)
        S = check_int("sim.substeps", substeps, low=1)
        N = plants.n
        Td = plants.Td
        kd = np.floor(Td / self.Ts + 1e-9).astype(np.int64)
        frac = Td - kd * self.Ts
        frac = np.where(frac < 1e-9 * self.Ts, 0.0, frac)
        self.kd, self.frac = kd, frac
        grid = np.linspace(0.0, self.Ts, S + 1)
        # S + 1 pieces per plant: the S equal ones with the one holding the switch split (a zero-length
        # piece at the end when there is no split, as SimplePlant then has S pieces)
        dist = np.min(np.abs(grid[None, :] - frac[:, None]), axis=1)
        split = (frac > 0.0) & (dist > 1e-9 * self.Ts)
        bounds = np.empty((N, S + 2))
        bounds[:, : S + 1] = grid
        bounds[:, S + 1] = np.where(split, frac, self.Ts)
        bounds.sort(axis=1)
        lengths = np.diff(bounds, axis=1)
        before = bounds[:, 1:] <= (frac + 1e-12 * self.Ts)[:, None]
        h_eq = np.full(N, grid[1] - grid[0])
        E_eq, G_eq = _zoh_batch(plants.J, plants.K, plants.B, h_eq)
        # split plants: piece q = [grid[q], f] (a) and q + 1 = [f, grid[q+1]] (b); others: no a/b pieces
        q = np.where(split, np.searchsorted(grid, frac) - 1, S + 1)
        qc = np.minimum(q, S - 1)
        rows = np.arange(N)
        la = np.where(split, lengths[rows, qc], 0.0)
        lb = np.where(split, lengths[rows, qc + 1], 0.0)
        E_a, G_a = _zoh_batch(plants.J, plants.K, plants.B, la)
        E_b, G_b = _zoh_batch(plants.J, plants.K, plants.B, lb)
        first = q
        Phi = np.broadcast_to(np.eye(2), (N, 2, 2)).copy()
        M = np.zeros((N, 2, S + 1))
        for j in range(S, -1, -1):
            is_a: BoolArray = np.equal(first, j)
            is_b: BoolArray = np.equal(first + 1, j)
            is_empty = (~split) & (j == S)
            Ej = np.where(is_a[:, None, None], E_a, np.where(is_b[:, None, None], E_b, E_eq))
            Gj = np.where(is_a[:, None], G_a, np.where(is_b[:, None], G_b, G_eq))
            Ej = np.where(is_empty[:, None, None], np.eye(2), Ej)
            Gj = np.where(is_empty[:, None], 0.0, Gj)
            M[:, :, j] = np.einsum("nij,nj->ni", Phi, Gj)
            Phi = np.einsum("nij,njk->nik", Phi, Ej)
        self.Phi = Phi
        self.M = M
        self._b_old = np.einsum("nij,nj->ni", M, before.astype(float))
        self._b_new = np.einsum("nij,nj->ni", M, (~before).astype(float))
        # the same pieces regrouped for the disturbance: the S grid pieces (midpoints shared by every
        # plant; zero weight on a split one) and each split plant's two pieces (its own midpoints)
        g = np.arange(S)
        layout = np.where(split[:, None] & (g[None, :] > q[:, None]), g[None, :] + 1, g[None, :])
        Meq = np.take_along_axis(M, np.broadcast_to(layout[:, None, :], (N, 2, S)), axis=2)
        Meq = np.where((split[:, None] & (g[None, :] == q[:, None]))[:, None, :], 0.0, Meq)
        self._Meq = Meq
        self._q = np.where(split, q, 0)
        self._grid_mid = grid[:-1] + 0.5 * np.diff(grid)
        self._split = split
        self._Ma = np.where(split[:, None], M[rows, :, qc], 0.0)
        self._Mb = np.where(split[:, None], M[rows, :, qc + 1], 0.0)
        self._mid_a = np.where(split, grid[qc] + 0.5 * la, 0.0)
        self._mid_b = np.where(split, frac + 0.5 * lb, 0.0)
        self._frac_pos = frac > 0.0
        self._rows = np.arange(N)
        self._same_kd = bool(np.all(kd == kd[0])) if N else True
        self._kd_max = int(kd.max()) if N else 0
        self._flat_off = self._rows - kd * N
        self._W0 = np.zeros((0, N))
        self._W1 = np.zeros((0, N))
        self._noise = np.zeros((1, N))
        self._hist = np.zeros((1, N))
        self._k = 0
        self._th = np.zeros(N)
        self._om = np.zeros(N)
        self._applied = np.zeros(N)

    @property
    def n(self) -> int:
        """Number of plants (rows)."""
        return self.plants.n

    def reset(self, tau_w: BatchTorqueFn, n_samples: int, sigma_rad: float, seeds: IntArray) -> FloatArray:
        """Rest state, no past commands; disturbance and noise for ``n_samples`` intervals; measured θ(0), rad."""
        n = check_int("n_samples", n_samples, low=1)
        N = self.n
        seeds = np.asarray(seeds, dtype=np.int64)
        if seeds.shape != (N,):
            raise ConfigError(f"seeds: expected {N} noise seeds, got shape {seeds.shape}")
        tk = np.arange(n) * self.Ts
        Meq = self._Meq
        if not getattr(tau_w, "per_row", False):  # the same disturbance for every row
            w_eq = np.asarray(tau_w(tk[:, None] + self._grid_mid[None, :]), dtype=float)
            W0 = w_eq @ Meq[:, 0, :].T
            W1 = w_eq @ Meq[:, 1, :].T
        else:
            W0 = np.zeros((n, N))
            W1 = np.zeros((n, N))
            for j, m in enumerate(self._grid_mid.tolist()):
                w = np.broadcast_to(np.asarray(tau_w(tk + m), dtype=float), (n, N))
                W0 += w * Meq[:, 0, j]
                W1 += w * Meq[:, 1, j]
        if np.any(self._split) and getattr(tau_w, "constant_on_pieces", False) and not getattr(tau_w, "per_row", False):
            # τw is constant over every grid piece (steps on the piece grid): the split pieces see the grid
            # piece's value, exactly, so their weights fold into that column
            Mf = np.zeros_like(Meq)
            rows = np.flatnonzero(self._split)
            Mf[rows, :, self._q[rows]] = self._Ma[rows] + self._Mb[rows]
            W0 += w_eq @ Mf[:, 0, :].T
            W1 += w_eq @ Mf[:, 1, :].T
        elif np.any(self._split):  # the split pieces (zero weights on the rows without a split)
            for mid, Mx in ((self._mid_a, self._Ma), (self._mid_b, self._Mb)):
                w = np.asarray(tau_w(np.asarray(tk[:, None] + mid[None, :], dtype=float)), dtype=float)
                W0 += w * Mx[:, 0]
                W1 += w * Mx[:, 1]
        self._W0 = W0
        self._W1 = W1
        self._noise = noise_batch(float(sigma_rad), seeds, n + 1)
        self._hist = np.zeros((n, N))
        self._k = 0
        self._th = np.zeros(N)
        self._om = np.zeros(N)
        self._applied = np.zeros(N)
        return np.asarray(self._noise[0].copy(), dtype=float)

    def _delayed(self, k: int, lag: int) -> FloatArray:
        """Commands sent ``kd + lag`` samples before sample k, per row (0 before the first)."""
        if self._same_kd:
            j = k - int(self.kd[0]) - lag
            return self._hist[j].copy() if j >= 0 else np.zeros(self.n)
        if k - self._kd_max - lag >= 0:  # every row has a past command: one flat gather
            return np.asarray(self._hist.ravel().take(k * self.n + self._flat_off - lag * self.n), dtype=float)
        idx = k - self.kd - lag
        vals = self._hist[np.maximum(idx, 0), self._rows]
        return np.asarray(np.where(idx >= 0, vals, 0.0), dtype=float)

    def advance(self, tau_cmd: FloatArray) -> FloatArray:
        """One sample with commands ``tau_cmd`` (N·m, clipped to ±τmax); measured θ one sample later, rad."""
        k = self._k
        tm = self.tau_max
        self._hist[k] = np.minimum(np.maximum(tau_cmd, -tm), tm)
        new = self._delayed(k, 0)
        old = self._delayed(k, 1)
        self._applied = np.where(self._frac_pos, old, new)
        P, bo, bn = self.Phi, self._b_old, self._b_new
        th, om = self._th, self._om
        th2 = P[:, 0, 0] * th + P[:, 0, 1] * om + self._W0[k] + bo[:, 0] * old + bn[:, 0] * new
        om2 = P[:, 1, 0] * th + P[:, 1, 1] * om + self._W1[k] + bo[:, 1] * old + bn[:, 1] * new
        self._th, self._om = th2, om2
        self._k = k + 1
        return np.asarray(th2 + self._noise[k + 1], dtype=float)

    @property
    def theta(self) -> FloatArray:
        """True roll angles now, rad."""
        return self._th

    @property
    def applied(self) -> FloatArray:
        """Torques applied at the start of the last interval, N·m."""
        return self._applied


@dataclass(frozen=True, eq=False)
class BatchResult:
    """N closed-loop runs of one controller on one scenario; time-major arrays (n, N) at the controller rate.

    Attributes mirror :class:`cwstab.simulate.closed_loop.SimResult`; the counters are (N,) arrays and
    ``step_ns`` is the wall time of one batched controller step divided by N (amortised per row), ns.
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
    """
    Ts = controller.Ts
    if abs(plant.Ts - Ts) > 1e-12 * Ts:
        raise ConfigError(f"plant Ts {plant.Ts} differs from the controller {controller.name!r} Ts {Ts}")
    if controller.n != plant.n:
        raise ConfigError(f"controller has {controller.n} rows, plant {plant.n}")
    n = round(duration_s / Ts) + 1
    N = plant.n
    controller.reset()
    theta = np.empty((n, N))
    meas = np.empty((n if full else 0, N))
    cmd = np.empty((n, N))
    applied = np.empty((n, N))
    what = np.empty((n if full else 0, N))
    step_ns = np.empty(n)
    clock = time.perf_counter_ns
    with np.errstate(invalid="ignore", over="ignore"):
        y = plant.reset(tau_w, n, sigma_rad, seeds)
        for k in range(n):
            theta[k] = plant.theta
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
    )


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
    return simulate_batch(
        ctrl,
        plant,
        tau_w or shared,
        scenario.duration_s,
        float(np.deg2rad(settings.noise.imu_sigma_deg)),
        seeds,
        arm_m=settings.wing.arm_m,
        edges=scenario.edges(),
        scenario=scenario.name,
        full=full,
    )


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
