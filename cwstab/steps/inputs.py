"""The inputs every step shares: the design model from a model.toml (or the nominal wing) and a ``--delay``."""

from __future__ import annotations

from pathlib import Path

from cwstab.artifacts.model_toml import design_model, read_design_model
from cwstab.fileio import sha256_file
from cwstab.model import RollModel


def load_model(model_path: Path | None, delay: float | None) -> tuple[RollModel, str]:
    """The design model and a description of its source (path and SHA-256, any ``--delay``).

    No path gives the nominal wing. A model without Td (not identifiable) needs ``delay``. A model with a
    motor lag Tm is designed with ``Td_eff = Td + Tm`` (and Tm = 0), stated in the source description
    (:func:`cwstab.artifacts.model_toml.design_model`).
    """
    if model_path is None:
        model, notes = design_model(RollModel.nominal(), delay)
        source = "nominal wing"
    else:
        model, notes = read_design_model(model_path, delay)
        source = f"{model_path} (sha256 {sha256_file(model_path)})"
    return model, "; ".join((source, *notes))
