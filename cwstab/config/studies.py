"""The settings of the studies run over many designs or plants: the Monte Carlo sweep, the tuner, the comparison.

``[sweep]`` (``cwstab sweep``, docs/sweep.md), ``[tune]`` (``cwstab tune``, docs/tune.md) and ``[compare]``
(``cwstab compare``, docs/cli.md): frozen
dataclasses with documented defaults, each field checked in ``__post_init__``. Re-exported by
:mod:`cwstab.config`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cwstab.errors import ConfigError
from cwstab.registry import DISTURBANCE_MODELS, names
from cwstab.validate import check_choice, check_int, check_scalar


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
    chunk_size: int = 2500
    """Samples per task (the unit of work and of retry on a cluster); 2500 measured near the best in one
    process and on 2 Dask workers (docs/sweep.md, ``bench/bench_sweep.py chunks``)."""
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
    """Wind models searched: a registered structure (``"constant"``, the paper's; ``"ramp"``; ``"gust"``), ``"both"``
    (a categorical choice between ``"constant"`` and ``"ramp"``, as before ``"any"``) or ``"any"`` (a categorical
    choice among every registered structure); each with its own poles, Kalman Q entries and settings (docs/tune.md)."""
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
        check_choice("tune.disturbance", self.disturbance, (*names(DISTURBANCE_MODELS), "both", "any"))
        check_scalar("tune.grid_rel", self.grid_rel, low=0.0, high=0.9)
        check_scalar("tune.grid_td_samples", self.grid_td_samples, low=0.0, high=20.0)
        check_int("tune.grid_points", self.grid_points, low=1, high=15)
        check_int("tune.noise_seeds", self.noise_seeds, low=1, high=100)
        check_int("tune.ensemble_samples", self.ensemble_samples, low=0, high=10_000_000)
        check_scalar("tune.max_not_settled", self.max_not_settled, low=0.0, high=1.0)
        check_int("tune.seed", self.seed, low=0, high=2**32 - 1)
        check_scalar("tune.chatter_factor", self.chatter_factor, low=0.0, low_open=True)


@dataclass(frozen=True)
class CompareSettings:
    """``cwstab compare`` (docs/cli.md): what the comparison runs beyond the design settings.

    Not part of a design: :meth:`cwstab.config.Settings.to_dict` (design.json, the digest, a sweep's rerun file)
    leaves the section out.
    """

    sensors: tuple[str, ...] = ()
    """Sensor sets compared side by side, as ``compare --sensors`` takes them (``"angle"``,
    ``"angle+gyro@100Hz"``, ``"standard"``, a ``.toml`` file …: :mod:`cwstab.compare.sensor_sets`); empty: one
    comparison with the config's own sensors. The option replaces the list; each set is checked when compare
    starts (one line naming ``compare.sensors``)."""

    def __post_init__(self) -> None:
        for i, v in enumerate(self.sensors):
            if not isinstance(v, str) or not v.strip():
                raise ConfigError(f"compare.sensors[{i}]: expected a sensor set such as 'angle+gyro@100Hz', got {v!r}")
