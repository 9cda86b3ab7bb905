"""One tuning trial: design from the trial's settings, then objectives and constraints.

Objectives (both minimised):

* ``worst_settle_s`` — the worst settling time (metrics.py) of the unconstrained MPC over the chosen
  scenarios and ``noise_seeds`` IMU-noise realisations (seeds from ``[noise] seed`` on), nominal plant
  (the single-run simulator, as ``compare``);
  a scenario that does not settle counts as :data:`NOT_SETTLED_S`;
* ``chatter_Nm`` — the steady-state RMS of the torque command caused by the IMU noise alone: the
  stationary covariance of the linear loop of :mod:`cwstab.design.loop` driven by white noise of σ
  through the observer gain (a discrete Lyapunov equation; exact for the unsaturated loop).

Constraints (feasible when <= 0, as optuna wants them):

* ``grid_worst_radius − 1`` — the spectral radius of the loop on every plant of the tuning grid (the
  identified model's 99 % interval widened to at least ±``grid_rel`` in J, K, B and ±``grid_td_samples``
  in Td; see :func:`tuning_grid`) must stay below 1;
* ``chatter − chatter_factor × the base design's chatter`` — the torque chatter may not exceed that multiple
  of the base design's (the base design is the one in ``settings``: the one to beat);
* ``not_settled_frac − max_not_settled`` — the fraction of an ensemble (plants drawn uniformly over the
  grid's box, one IMU-noise seed each) that does not settle on ``ensemble_scenario``, simulated with the
  sweep's batched engine (:mod:`cwstab.simulate.batch`). Skipped (counted as 1) when the grid already fails.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from cwstab.artifacts.model_toml import read_model_file
from cwstab.config import Settings, TuneSettings
from cwstab.controllers.mpc import UNCONSTRAINED, EstimationMPC
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.design.loop import (
    closed_loop,
    loop_matrices,
    model_batch,
    mpc_realisation,
    plant_from_discrete,
    spectral_radii,
)
from cwstab.errors import CwstabError
from cwstab.metrics import compute_metrics, plant_settling
from cwstab.metrics_batch import batch_metrics
from cwstab.model import RollModel
from cwstab.simulate.batch import PlantBatch as SimPlants
from cwstab.simulate.batch import run_batch
from cwstab.simulate.closed_loop import make_plant, simulate
from cwstab.simulate.scenarios import Scenario, check_faults, select_scenarios

NOT_SETTLED_S = 1000.0
"""Settling time a scenario that does not settle counts as in the objective, s."""
Z99 = 2.5758293035489
"""Two-sided 99 % normal quantile."""


@dataclass(frozen=True)
class TuningGrid:
    """The plants every design must keep stable: J, K, B × factors, Td + offsets (s)."""

    J: tuple[float, ...]
    K: tuple[float, ...]
    B: tuple[float, ...]
    dTd_s: tuple[float, ...]
    source: str

    @property
    def n(self) -> int:
        """Number of plants."""
        return len(self.J) * len(self.K) * len(self.B) * len(self.dTd_s)

    def describe(self) -> str:
        """One line for tune.md."""
        return (
            f"J ×{self.J[0]:.3g}…{self.J[-1]:.3g}, K ×{self.K[0]:.3g}…{self.K[-1]:.3g}, "
            f"B ×{self.B[0]:.3g}…{self.B[-1]:.3g}, Td {self.dTd_s[0]:+.3g}…{self.dTd_s[-1]:+.3g} s "
            f"({self.n} plants; {self.source})"
        )


def read_stderr(model_path: Path | str | None) -> dict[str, float]:
    """The known (finite) standard errors of a model.toml's ``[stderr]`` (SI; empty without a path).

    A NaN or inf standard error (identify could not estimate it) is left out: the grid then uses the
    stated least width for that parameter. A bad file raises :class:`cwstab.errors.ModelError`.
    """
    return {} if model_path is None else read_model_file(model_path).known_stderr()


def tuning_grid(model: RollModel, Ts: float, tune: TuneSettings, stderr: dict[str, float] | None = None) -> TuningGrid:
    """The grid: the 99 % interval of each identified parameter, at least ±grid_rel (±grid_td_samples·Ts on Td)."""
    stderr = stderr or {}
    half: dict[str, float] = {}
    for k, v in (("J", model.J), ("K", model.K), ("B", model.B)):
        half[k] = max(tune.grid_rel, Z99 * stderr.get(k, 0.0) / v if v > 0 else 0.0)
    td_half = max(tune.grid_td_samples * Ts, Z99 * stderr.get("Td", 0.0))
    n = tune.grid_points

    def axis(h: float) -> tuple[float, ...]:
        return tuple(np.linspace(1 - h, 1 + h, n).tolist()) if n > 1 else (1.0,)

    td = tuple(np.linspace(-td_half, td_half, n).tolist()) if n > 1 else (0.0,)
    td = tuple(o for o in td if model.delay + o >= 0)
    src = "99 % interval of model.toml's [stderr]" if stderr else "no [stderr]: the stated least widths"
    return TuningGrid(axis(half["J"]), axis(half["K"]), axis(half["B"]), td, src)


def grid_radii(design: EstimationMPCDesign, grid: TuningGrid) -> np.ndarray:
    """Spectral radius of the loop on every plant of ``grid`` (the controller fixed at its design)."""
    JJ, KK, BB, OO = np.meshgrid(grid.J, grid.K, grid.B, grid.dTd_s, indexing="ij")
    plants = model_batch(design.model, design.Ts, J=JJ, K=KK, B=BB, dTd=OO)
    return spectral_radii(loop_matrices(mpc_realisation(design), plants))


def chatter_rms(design: EstimationMPCDesign, sigma_rad: float) -> float:
    """Stationary RMS of the torque command from white IMU noise of σ (rad) on the nominal loop, N·m."""
    loop = closed_loop(mpc_realisation(design), plant_from_discrete(design.dm))
    M = loop.A[0]
    if float(np.max(np.abs(np.linalg.eigvals(M)))) >= 1.0:
        return math.inf
    Nn = loop.B[0][:, loop.inputs.index("imu_noise")]  # the noise enters as the reading does
    r = loop.C[loop.outputs.index("tau_m")]
    P = scipy.linalg.solve_discrete_lyapunov(M, np.outer(Nn, Nn) * sigma_rad**2)
    return float(math.sqrt(max(float(r @ P @ r), 0.0)))


@dataclass(frozen=True)
class Evaluation:
    """What one trial measured (see the module docstring)."""

    worst_settle_s: float
    chatter_Nm: float
    grid_worst_radius: float
    grid_unstable: int
    not_settled_frac: float
    settle_s: dict[str, float] = field(default_factory=dict)
    peak_m: dict[str, float] = field(default_factory=dict)
    error: str = ""

    def attrs(self) -> dict[str, Any]:
        """JSON-safe user attributes of the trial."""
        return {
            "worst_settle_s": self.worst_settle_s,
            "chatter_Nm": self.chatter_Nm,
            "grid_worst_radius": self.grid_worst_radius,
            "grid_unstable": self.grid_unstable,
            "not_settled_frac": self.not_settled_frac,
            "settle_s": {k: _finite(v) for k, v in self.settle_s.items()},
            "peak_m": dict(self.peak_m),
            "error": self.error,
        }


def _finite(v: float) -> float:
    return NOT_SETTLED_S if not math.isfinite(v) else v


class Evaluator:
    """Evaluates designs against one model, settings, scenarios, grid and ensemble (built once).

    Parameters
    ----------
    model : RollModel
        Design model and nominal plant.
    settings : Settings
        The base settings (``[tune]`` included); a trial changes ``[mpc]`` and ``[observer]``.
    stderr : dict, optional
        ``[stderr]`` of the model (widens the grid to its 99 % interval).
    """

    def __init__(self, model: RollModel, settings: Settings, stderr: dict[str, float] | None = None) -> None:
        self.model = model
        self.stderr = dict(stderr or {})
        self.settings = settings
        self.tune = settings.tune
        self.scenarios: list[Scenario] = select_scenarios(settings, list(self.tune.scenarios) or None, model=model)
        self.grid = tuning_grid(model, settings.mpc.Ts, self.tune, stderr)
        self.sigma = float(np.deg2rad(settings.noise.imu_sigma_deg))
        n = self.tune.ensemble_samples
        self.ens_scenario = select_scenarios(settings, [self.tune.ensemble_scenario], model=model)[0] if n else None
        for sc in [*self.scenarios, *([self.ens_scenario] if self.ens_scenario is not None else [])]:
            check_faults(sc, settings)  # a fault on an IMU the config lacks: one line, before the storage
        rng = np.random.default_rng(self.tune.seed)
        box = {k: (min(v), max(v)) for k, v in (("J", self.grid.J), ("K", self.grid.K), ("B", self.grid.B))}
        self.ensemble = SimPlants(
            model.J * rng.uniform(*box["J"], n),
            model.K * rng.uniform(*box["K"], n),
            model.B * rng.uniform(*box["B"], n),
            np.maximum(model.delay + rng.uniform(min(self.grid.dTd_s), max(self.grid.dTd_s), n), 0.0),
        )
        self.seeds = rng.integers(0, 2**31 - 1, n, dtype=np.int64)
        try:
            self.base_chatter = chatter_rms(design_estimation_mpc(model, settings), self.sigma)
        except CwstabError:
            self.base_chatter = math.inf

    def evaluate(self, settings: Settings) -> Evaluation:
        """Objectives and constraints of the design ``settings`` describe (a design error: infeasible)."""
        try:
            design = design_estimation_mpc(self.model, settings)
        except CwstabError as exc:
            return Evaluation(NOT_SETTLED_S, 1e9, math.inf, self.grid.n, 1.0, error=str(exc))
        radii = grid_radii(design, self.grid)
        worst_r = float(radii.max())
        chatter = chatter_rms(design, self.sigma)
        settle: dict[str, float] = {}
        peak: dict[str, float] = {}
        ctrl = EstimationMPC(design, None, name=UNCONSTRAINED.name)
        for sc in self.scenarios:
            for i in range(self.tune.noise_seeds):  # the worst over the noise realisations
                s_i = settings
                if i:
                    s_i = dataclasses.replace(
                        settings, noise=dataclasses.replace(settings.noise, seed=settings.noise.seed + i)
                    )
                res = simulate(ctrl, make_plant(self.model, s_i, design.Ts), sc, s_i)
                met = compute_metrics(res, plant_settling(self.model, settings))
                if i == 0 or _finite(met.settling_time_s) > _finite(settle[sc.name]):
                    settle[sc.name] = met.settling_time_s
                peak[sc.name] = max(peak.get(sc.name, 0.0), met.peak_tip_m)
        worst = max((_finite(v) for v in settle.values()), default=0.0)
        frac = 1.0
        if worst_r < 1.0:
            frac = self.not_settled(design, settings)
        return Evaluation(
            worst_settle_s=worst,
            chatter_Nm=chatter if math.isfinite(chatter) else 1e9,
            grid_worst_radius=worst_r if math.isfinite(worst_r) else 1e9,
            grid_unstable=int(np.count_nonzero(radii >= 1.0)),
            not_settled_frac=frac,
            settle_s=settle,
            peak_m=peak,
        )

    def not_settled(self, design: EstimationMPCDesign, settings: Settings, n: int | None = None) -> float:
        """Fraction of the (first ``n``) ensemble rows that do not settle on the ensemble scenario."""
        if self.ens_scenario is None or self.ensemble.n == 0:
            return 0.0
        rows = slice(0, n if n is not None else self.ensemble.n)
        plants = self.ensemble.take(rows)
        res = run_batch(
            UNCONSTRAINED.name, self.model, settings, plants, self.ens_scenario, self.seeds[rows], design=design
        )
        st = batch_metrics(res)["settling_time_s"]
        return float(np.mean(~np.isfinite(st)))

    def constraints(self, ev: Evaluation) -> tuple[float, float, float]:
        """optuna constraint values (<= 0 feasible): grid radius − 1, not-settled excess, chatter excess (N·m)."""
        cap = self.tune.chatter_factor * self.base_chatter
        return (
            ev.grid_worst_radius - 1.0,
            ev.not_settled_frac - self.tune.max_not_settled,
            ev.chatter_Nm - cap if math.isfinite(cap) else 0.0,
        )
