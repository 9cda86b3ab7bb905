"""The inputs every step shares: the design model from a model.toml (or the nominal wing) and a ``--delay``."""

from __future__ import annotations

from pathlib import Path

from cwstab.artifacts.model_toml import read_model_toml
from cwstab.errors import ModelError
from cwstab.fileio import sha256_file
from cwstab.model import TD_MAX, RollModel
from cwstab.validate import check_scalar


def load_model(model_path: Path | None, delay: float | None) -> tuple[RollModel, str]:
    """The design model and a description of its source (path and SHA-256, any ``--delay``).

    No path gives the nominal wing. A model without Td (not identifiable) needs ``delay``. A model with a
    motor lag Tm is designed with ``Td_eff = Td + Tm`` (and Tm = 0), stated in the source description.
    """
    if delay is not None:
        delay = check_scalar("--delay", delay, low=0.0, high=TD_MAX, error=ModelError)
    if model_path is None:
        model, source = RollModel.nominal(), "nominal wing"
    else:
        model = read_model_toml(model_path)
        source = f"{model_path} (sha256 {sha256_file(model_path)})"
        if model.Td is None and delay is None:
            raise ModelError(
                f"{model_path}: the model has no Td (the delay was not identifiable); give it with --delay SECONDS"
            )
    if delay is not None:
        model = model.with_delay(delay)
        source += f"; Td = {delay:.17g} s from --delay"
    if model.Tm > 0.0:  # the documented approximation (docs/identify.md): a motor lag acts as added delay
        eff = model.effective_delay
        source += f"; motor lag Tm = {model.Tm:.6g} s taken as delay: Td_eff = Td + Tm = {eff:.6g} s"
        model = RollModel(model.J, model.K, model.B, eff)
    return model, source
