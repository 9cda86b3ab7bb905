"""``cwstab config --dump``: the settings a design of the model would use, each with its unit and source.

Everything a step resolves for the plant is shown as that step resolves it, so the dump is what ``design``,
``sweep`` and ``tune`` will run with, not the wing's numbers:

* the IMU σ as :func:`cwstab.steps.inputs.plant_settings` chooses it (the identified ``[noise]`` of the
  model.toml under ``--noise auto``);
* the design defaults that scale with the plant (:func:`cwstab.design.defaults.apply_defaults`);
* the ``[tune]`` ranges a config leaves out, in the plant's scale (:func:`cwstab.tune.scale.plant_tune`);
* the sweep's default scenario list, the plant's own off the paper's wing
  (:func:`cwstab.simulate.plant_scenarios.sweep_names`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from cwstab.config import Settings
from cwstab.design.dump import dump_text
from cwstab.model import RollModel
from cwstab.simulate.plant_scenarios import sweep_names
from cwstab.steps.inputs import plant_settings
from cwstab.tune.scale import scaled_ranges, tune_keys_given


def plant_rows(model: RollModel, design_settings: Settings, config: Path | None) -> dict[str, tuple[Any, str]]:
    """The settings resolved for the plant beyond the design's defaults: ``key -> (value, source)``.

    ``design_settings`` are the design's (defaults resolved); ``config`` the file whose ``[tune]`` keys keep their
    absolute meaning.
    """
    out: dict[str, tuple[Any, str]] = {}
    given = tune_keys_given(config)
    _, ranges = scaled_ranges(model, design_settings)
    for r in ranges:
        key = f"tune.{r.key}"
        if r.key in given:
            out[key] = (getattr(design_settings.tune, r.key), "given (scaled with the plant otherwise)")
        else:
            out[key] = (r.value, f"scaled: {r.rule}")
    names = design_settings.sweep.scenarios
    plant = sweep_names(tuple(names), model)
    if plant != tuple(names):
        why = "scaled: the plant's own set off the paper's wing (the wing's lb steps on it)"
        out["sweep.scenarios"] = (plant, why)
    return out


def dump_settings(settings: Settings, model: RollModel, model_path: Path | None, config: Path | None) -> str:
    """The dump's text (module doc) for ``settings`` (the config's, ``--tau-max`` applied) and ``model``.

    Raises
    ------
    ConfigError
        A scaled value outside its range, or a plant without a time scale for the ``[tune]`` ranges.
    """
    design_settings, choice = plant_settings(settings, model, model_path, config)
    chosen = dataclasses.replace(settings, noise=dataclasses.replace(settings.noise, imu_sigma_deg=choice.sigma_deg))
    resolved = plant_rows(model, design_settings, config)
    if choice.origin == "identified":
        resolved["noise.imu_sigma_deg"] = (choice.sigma_deg, f"identified: {choice.reason}")
    return dump_text(chosen, model, resolved)
