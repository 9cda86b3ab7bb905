"""Ensembles as data: which plants, noise and turbulence seeds a sweep runs.

An :class:`Ensemble` holds, per sample i, the plant's J, K, B, Td (SI), its IMU-noise seed, its turbulence
seed and (motors plant) its motor-parameter factors. It is drawn once, in full, from ``[sweep] seed`` before
any chunk runs, so a sample's plant and seeds do not depend on the chunking or on the workers.

Plant sources
-------------
``covariance``
    Joint normal around the identified model with the covariance of ``model.toml``: the ``[covariance]`` table
    (``names = ["J", "K", "B", "Td"]``, the identified ones, SI; ``matrix = [[...]]``) when present, else the
    diagonal of the known (finite) ``[stderr]`` squares (no correlation known). Parameters the table does not
    name are held at the model's value (:meth:`cwstab.artifacts.model_toml.ModelFile.spread`).
``nominal``
    No parameter spread (the noise and the turbulence still vary per sample).

A per-parameter distribution (``[sweep] J = "normal(6374.5, 300)"``, ``uniform(low, high)``,
``lognormal(median, sigma_ln)``) replaces the source for that parameter (drawn independently).
Physically impossible draws (J <= 0, K, B or Td < 0) are redrawn (a truncated distribution), with a
bounded number of attempts.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from cwstab.artifacts.model_toml import Covariance, read_model_file
from cwstab.config import MotorSettings, SweepSettings
from cwstab.errors import ConfigError
from cwstab.model import RollModel
from cwstab.simulate.batch import IntArray, PlantBatch
from cwstab.validate import FloatArray, check_scalar

PARAMS = ("J", "K", "B", "Td")
"""The roll-model parameters a sweep may spread."""
DISTRIBUTIONS = ("normal", "uniform", "lognormal")
"""The per-parameter distributions."""
MOTOR_PARAMS = tuple(f.name for f in fields(MotorSettings))
"""The motor parameters the motors plant spreads (``[sweep] motor_spread``)."""


@dataclass(frozen=True)
class Distribution:
    """One parameter's stated distribution (SI)."""

    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` draws."""
        if self.kind == "normal":
            return np.asarray(rng.normal(self.a, self.b, n), dtype=float)
        if self.kind == "uniform":
            return np.asarray(rng.uniform(self.a, self.b, n), dtype=float)
        return np.asarray(self.a * np.exp(rng.normal(0.0, self.b, n)), dtype=float)


_DIST_RE = re.compile(r"^\s*([a-z_]+)\s*\(\s*([^,()]+)\s*,\s*([^,()]+)\s*\)\s*$")


def parse_distribution(name: str, text: str) -> Distribution:
    """``"normal(m, s)"`` / ``"uniform(lo, hi)"`` / ``"lognormal(median, s_ln)"`` → Distribution (errors name it)."""
    m = _DIST_RE.match(text)
    if not m:
        raise ConfigError(f"{name}: expected e.g. 'normal(mean, std)', 'uniform(low, high)', got {text!r}")
    kind = m.group(1)
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"{name}: unknown distribution {kind!r} (expected one of {', '.join(DISTRIBUTIONS)})")
    try:
        a, b = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise ConfigError(f"{name}: expected two numbers in {text!r}") from None
    check_scalar(f"{name}.{'low' if kind == 'uniform' else 'first'}", a)
    if kind == "uniform":
        check_scalar(f"{name}.high", b, low=a)
    else:
        check_scalar(f"{name}.{'std' if kind == 'normal' else 'sigma_ln'}", b, low=0.0)
        if kind == "lognormal":
            check_scalar(f"{name}.median", a, low=0.0, low_open=True)
    return Distribution(kind, a, b)


def read_covariance(path: Path | str) -> Covariance | None:
    """The spread of J, K, B, Td a sweep draws from a model.toml (:meth:`ModelFile.spread`).

    The ``[covariance]`` table, a fitted motor lag Tm marginalised out (the batched plant has none),
    else a diagonal from the known ``[stderr]``, else None. A bad file raises :class:`ModelError`.
    """
    return read_model_file(path).spread(PARAMS)


@dataclass(frozen=True, eq=False)
class Ensemble:
    """The samples of a sweep (arrays of length N).

    Attributes
    ----------
    J, K, B, Td : arrays
        Plant parameters, SI.
    noise_seed, turb_seed : int arrays
        Per-sample seeds of the IMU noise and of the turbulence realisation.
    motor_factor : (N, len(MOTOR_PARAMS)) array
        Multipliers of the [motors] parameters (ones without spread).
    source : str
        How the plants were drawn (for sweep.md).
    spread : tuple of str
        The parameters that vary.
    """

    J: FloatArray
    K: FloatArray
    B: FloatArray
    Td: FloatArray
    noise_seed: IntArray
    turb_seed: IntArray
    motor_factor: FloatArray
    source: str
    spread: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.J.size)

    def plants(self, rows: slice | IntArray = slice(None)) -> PlantBatch:
        """The plants of ``rows``."""
        return PlantBatch(self.J[rows], self.K[rows], self.B[rows], self.Td[rows])

    def model(self, i: int) -> RollModel:
        """Sample ``i``'s plant."""
        return RollModel(float(self.J[i]), float(self.K[i]), float(self.B[i]), float(self.Td[i]))

    def motors(self, base: MotorSettings, i: int) -> MotorSettings:
        """Sample ``i``'s motor parameters."""
        vals = {k: getattr(base, k) * float(self.motor_factor[i, j]) for j, k in enumerate(MOTOR_PARAMS)}
        return MotorSettings(**vals)


def sample_seeds(seed: int, n: int) -> tuple[IntArray, IntArray]:
    """Per-sample (noise, turbulence) seeds from ``seed`` (independent streams).

    52-bit: a config's integers pass through a float in :func:`cwstab.validate.check_int`, exact below 2⁵³.
    """
    state = np.random.SeedSequence(seed).generate_state(2 * n, dtype=np.uint64).reshape(n, 2)
    s = (state >> np.uint64(12)).astype(np.int64)
    return s[:, 0].copy(), s[:, 1].copy()


def build_ensemble(
    model: RollModel,
    sweep: SweepSettings,
    covariance: Covariance | None = None,
    *,
    motor_spread: float | None = None,
) -> Ensemble:
    """Draw the ensemble of ``sweep.samples`` samples around ``model`` (see the module docstring).

    Raises
    ------
    ConfigError
        A bad distribution, or ``source = "covariance"`` without a covariance.
    """
    n = sweep.samples
    rng = np.random.default_rng(sweep.seed)
    nominal = {"J": model.J, "K": model.K, "B": model.B, "Td": model.delay}
    stated = {p: parse_distribution(f"sweep.{p}", getattr(sweep, p)) for p in PARAMS if getattr(sweep, p)}
    from_cov = [p for p in PARAMS if p not in stated]
    cov_names: list[str] = []
    L = np.zeros((0, 0))
    if sweep.source == "covariance" and from_cov:
        if covariance is None:
            raise ConfigError(
                "sweep.source: 'covariance' needs a model.toml with [covariance] or [stderr] (--model); "
                "or set source = 'nominal' or a distribution per parameter"
            )
        keep = [i for i, p in enumerate(covariance.names) if p in from_cov]
        cov_names = [covariance.names[i] for i in keep]
        C = covariance.matrix[np.ix_(keep, keep)]
        w, V = np.linalg.eigh(C)
        L = V * np.sqrt(np.clip(w, 0.0, None))
    out = {p: np.full(n, float(nominal[p])) for p in PARAMS}
    todo = np.arange(n)
    for _ in range(100):  # truncation by redrawing the impossible samples
        m = todo.size
        if cov_names:
            z = rng.standard_normal((m, len(cov_names))) @ L.T
            for j, p in enumerate(cov_names):
                out[p][todo] = nominal[p] + z[:, j]
        for p, d in stated.items():
            out[p][todo] = d.draw(rng, m)
        bad = (out["J"] <= 0) | (out["K"] < 0) | (out["B"] < 0) | (out["Td"] < 0)
        todo = np.flatnonzero(bad)
        if todo.size == 0:
            break
    else:
        raise ConfigError("sweep: the distributions give impossible plants (J <= 0 or K, B, Td < 0) too often")
    spread_rel = sweep.motor_spread if motor_spread is None else motor_spread
    mf = (
        np.exp(rng.normal(0.0, spread_rel, (n, len(MOTOR_PARAMS))))
        if spread_rel > 0
        else np.ones((n, len(MOTOR_PARAMS)))
    )
    noise_seed, turb_seed = sample_seeds(sweep.seed, n)
    spread = tuple(p for p in PARAMS if p in stated or p in cov_names)
    parts = [f"{p} ~ {getattr(sweep, p)}" for p in stated]
    if cov_names and covariance is not None:
        parts.append(f"covariance of {', '.join(cov_names)} ({covariance.origin})")
    src = ", ".join(parts)
    return Ensemble(
        J=out["J"],
        K=out["K"],
        B=out["B"],
        Td=out["Td"],
        noise_seed=noise_seed,
        turb_seed=turb_seed,
        motor_factor=mf,
        source=src or "nominal plant",
        spread=spread,
    )
