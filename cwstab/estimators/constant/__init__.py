"""The paper's constant wind torque: ``τw(k+1) = τw(k)``, observer states (θ, θ', τw)."""

from __future__ import annotations

import numpy as np

from cwstab.config import ObserverSettings
from cwstab.estimators.spec import DisturbanceStructure
from cwstab.validate import FloatArray


def wind_rows(Ts: float, obs: ObserverSettings) -> FloatArray:
    """``[[1]]``: τw holds from sample to sample (``Ts`` s and ``obs`` unused)."""
    return np.ones((1, 1))


SPEC = DisturbanceStructure(
    name="constant",
    description="the paper's: τw(k+1) = τw(k) (3 observer states)",
    n_states=3,
    wind_rows=wind_rows,
)
