"""The one list of controller families: each folder and the names of the controllers it declares.

Adding a family is its folder ``controllers/<family>/`` and one line in :data:`FAMILIES`
(docs/architecture.md). :data:`cwstab.controllers.registry.CONTROLLERS` imports each folder listed here and
takes its ``SPECS`` (or ``SPEC``); the names are written out because ``cwstab --help`` builds every command's
options without numpy/scipy/cvxpy, so the CLI quotes :data:`REGISTERED_NAMES` instead of the registry's
(a test checks each folder's specs carry exactly its names here).
"""

FAMILIES: dict[str, tuple[str, ...]] = {
    "pid": ("pid",),
    "pid_ff": ("pid_ff",),
    "mpc": ("mpc_unconstrained", "mpc_constrained"),
}
"""Family folder under ``cwstab/controllers/`` → the names of its specs, in report order."""

REGISTERED_NAMES: tuple[str, ...] = tuple(n for names in FAMILIES.values() for n in names)
"""The names of :data:`cwstab.controllers.registry.CONTROLLERS`, in report order."""

SWEEP_DEFAULT = ("pid", "mpc_unconstrained", "mpc_constrained")
"""``[sweep] controllers`` by default (:class:`cwstab.config.SweepSettings`; a test checks they are equal)."""
