"""The target step: a design measured on the Cortex-M4F (``cwstab design --target``, ``make pil``).

:func:`measure_target` draws the sweep ensemble the iteration bound samples (:func:`ensemble_spec`:
what ``cwstab sweep --model MODEL`` would draw with the same settings) and runs
:func:`cwstab.verify.on_target.measure_on_target` (footprint, iteration bound, PIL → embedded.json).
``make pil`` is ``cwstab design --out build/pil --target cortex-m4`` (docs/pil.md); :func:`target_failure`
is its check (the exit status 1 of ``cwstab design --target``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.errors import ConfigError, ModelError
from cwstab.model import RollModel
from cwstab.steps.inputs import load_model
from cwstab.sweep.ensemble import read_covariance
from cwstab.sweep.spec import build_spec
from cwstab.verify.on_target import TargetRun, measure_on_target
from cwstab.verify.qp_bound import EnsembleSpec

ENSEMBLE_PLANTS = 200
"""Plants of the sweep ensemble simulated for the iteration bound (the first ones drawn; 200 = `make sweep`)."""

PIL_TOLERANCE = 1e-3
"""Largest |τ_target − τ_Python| / τmax the PIL suite may show (tests/test_pil.py asserts the same)."""


def ensemble_spec(
    design: EstimationMPCDesign, settings: Settings, model_path: Path | None, n_plants: int = ENSEMBLE_PLANTS
) -> EnsembleSpec | str:
    """The first ``n_plants`` plants (and seeds, scenarios) of the sweep ensemble around ``design.model``.

    Returns the reason instead when there is no ensemble: no model file with ``[covariance]`` or
    ``[stderr]`` (the nominal wing) and no ``[sweep]`` distribution, or no parameter spread.
    """
    sw = settings.sweep
    if model_path is None and sw.source == "covariance" and not any((sw.J, sw.K, sw.B, sw.Td)):
        return "no sweep ensemble: no model file with [covariance] or [stderr] (nominal wing), no [sweep] distribution"
    try:
        cov = read_covariance(model_path) if model_path is not None else None
        spec = build_spec(design.model, settings, cov)
    except (ConfigError, ModelError) as exc:
        return f"no sweep ensemble ({exc})"
    ens = spec.ensemble
    if not ens.spread:
        return "no sweep ensemble (no parameter spread)"
    rows = np.arange(min(n_plants, ens.n))
    source = f"{ens.source}; [sweep] seed {sw.seed}, first {rows.size} of {ens.n} samples"
    return EnsembleSpec(ens.plants(rows), ens.noise_seed[rows], ens.turb_seed[rows], tuple(spec.scenarios), source)


def measure_target(
    design: EstimationMPCDesign,
    settings: Settings,
    design_dir: Path,
    *,
    model_path: Path | None,
    model_label: str,
    design_hash: str,
    install: bool = True,
    out: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> TargetRun:
    """Measure ``design`` (exported in ``design_dir``) on the Cortex-M4F, the bound over its sweep ensemble included."""
    return measure_on_target(
        design,
        settings,
        design_dir,
        ensemble=ensemble_spec(design, settings, model_path),
        model_label=model_label,
        design_hash=design_hash,
        install=install,
        out=out,
        progress=progress,
    )


def target_design_model(model_path: Path | None) -> RollModel:
    """The model ``main`` designs on: the nominal wing, or the model.toml's design model (Td_eff = Td + Tm).

    Raises
    ------
    ModelError
        A bad model.toml, or one without Td.
    """
    return load_model(model_path, None)[0]


def pil_line(run: TargetRun) -> str | None:
    """The PIL verdict line (None when the PIL did not run)."""
    if run.worst_pil_error is None:
        return None
    return (
        f"largest |tau_target - tau_python| over the suite: {run.worst_pil_error:.2e} tau_max "
        f"(required <= {PIL_TOLERANCE:g})"
    )


def target_failure(run: TargetRun) -> str | None:
    """Why ``run`` fails the target check, or None.

    It fails when the PIL ran and the target's commands differ from Python's by more than
    :data:`PIL_TOLERANCE` τmax (the exported C then computes another controller). A PIL that did not
    run (no QEMU) and an iteration cap short of its margin are no failure here: embedded.json and
    design.md's "On the target" section state them.
    """
    if run.worst_pil_error is not None and run.worst_pil_error > PIL_TOLERANCE:
        return f"on the target: the PIL differs from Python by {run.worst_pil_error:.2e} tau_max (> {PIL_TOLERANCE:g})"
    return None
