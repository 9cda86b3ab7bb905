"""The ``model.toml`` writer, kept here for existing imports; it lives in :mod:`cwstab.artifacts.model_toml`."""

from __future__ import annotations

from cwstab.artifacts.model_toml import model_toml_text, write_model_toml

__all__ = ["model_toml_text", "write_model_toml"]
