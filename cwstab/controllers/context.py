"""What a controller is built from (the argument of every ``build_*`` function of the controller registry)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cwstab.config import Settings
from cwstab.design.bundle import EstimationMPCDesign, design_estimation_mpc
from cwstab.model import RollModel


@dataclass(eq=False)
class BuildContext:
    """What a controller is built from: the design model, the settings and (made once, on demand) the MPC design.

    Attributes
    ----------
    model : RollModel
        The design model.
    settings : Settings
        All settings.
    mpc_design : EstimationMPCDesign or None
        A given design (``cwstab compare --design DIR``: the gains of design.json); designed from
        ``model`` and ``settings`` on first use otherwise.
    design_dir : Path or None
        The design directory ``mpc_design`` was read from (its exported C files: a builder of a
        compiled-C controller loads them from here), else None.
    """

    model: RollModel
    settings: Settings
    mpc_design: EstimationMPCDesign | None = None
    design_dir: Path | None = None

    @property
    def design(self) -> EstimationMPCDesign:
        """The estimation-based MPC design (observer, MPC gains, QP data, gate) of this context."""
        if self.mpc_design is None:
            self.mpc_design = design_estimation_mpc(self.model, self.settings)
        return self.mpc_design
