"""Moved to :mod:`cwstab.estimators.gains` (the estimator is its own block); kept as an alias for old imports."""

from cwstab.estimators.gains import (
    ObserverDesign,
    check_poles,
    dare_residual,
    design_observer,
    kalman_observer,
    place_observer,
)

__all__ = ["ObserverDesign", "check_poles", "dare_residual", "design_observer", "kalman_observer", "place_observer"]
