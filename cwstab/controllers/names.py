"""The registered controller names written out, for texts that must not import the library.

``cwstab --help`` builds every command's options without numpy/scipy/cvxpy, so the CLI quotes these
instead of :data:`cwstab.controllers.registry.CONTROLLER_NAMES` (the registry asserts they are equal).
"""

REGISTERED_NAMES = ("pid", "pid_ff", "mpc_unconstrained", "mpc_constrained")
"""The names of :data:`cwstab.controllers.registry.CONTROLLERS`, in report order."""

SWEEP_DEFAULT = ("pid", "mpc_unconstrained", "mpc_constrained")
"""``[sweep] controllers`` by default (:class:`cwstab.config.SweepSettings`; a test checks they are equal)."""
