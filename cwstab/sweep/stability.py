"""Is a sampled plant stable under a controller? The spectral radius of the linear closed loop, per plant.

"Unstable" in a sweep means: the closed loop of the controller's *linear* law (no saturation, no sensor
fault) on the sample's plant has an eigenvalue on or outside the unit circle. Saturation then bounds the
response to a limit cycle rather than letting it diverge, so this is the stricter, simulation-independent
verdict (the simulated metrics show what the saturated loop does). The loop is the one interconnection of
:func:`cwstab.design.loop.closed_loop`: the plants' realisation (discretised at the controller's sample
time) with the realisation the controller's family gives (:attr:`ControllerSpec.realise` of the registry;
the constrained MPC's is the explicit law's, which it runs while no bound is active).
"""

from __future__ import annotations

from cwstab.config import Settings
from cwstab.controllers.context import BuildContext
from cwstab.controllers.registry import linear_realisation
from cwstab.design.bundle import EstimationMPCDesign
from cwstab.design.loop import discretize_batch, loop_matrices, spectral_radii
from cwstab.simulate.batch import PlantBatch
from cwstab.validate import FloatArray


def loop_matrices_of(name: str, design: EstimationMPCDesign, settings: Settings, plants: PlantBatch) -> FloatArray:
    """Stacked loop matrices (N, m, m) of the registered controller ``name``'s linear law on each plant.

    State ``(θ, θ', τm(k−1) … τm(k−n), the controller's states)``; the controller is built as ``compare`` builds it
    (from ``design`` and ``settings``), its realisation asked of its family.
    """
    ctrl = linear_realisation(name, BuildContext(model=design.model, settings=settings, mpc_design=design))
    dp = discretize_batch(plants.J, plants.K, plants.B, plants.Td, ctrl.dt)
    return loop_matrices(ctrl, dp)


def linear_radius(name: str, design: EstimationMPCDesign, settings: Settings, plants: PlantBatch) -> FloatArray:
    """Spectral radius of controller ``name``'s linear loop on each plant, (N,)."""
    return spectral_radii(loop_matrices_of(name, design, settings, plants))
