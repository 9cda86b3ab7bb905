"""cwstab: estimation-based MPC for crosswind roll stabilisation of a large buoyant wing.

The package follows the data flow ``log -> identify -> model -> design -> controllers ->
simulate -> metrics -> report/export``; nothing is computed or read at import time.
"""

__version__ = "0.2.0"

__all__ = ["__version__"]
