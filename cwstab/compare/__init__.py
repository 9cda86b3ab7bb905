"""Compare controllers on scenarios: orchestration (``run``), files (``outputs``), page (``page``), the table.

Import the submodule you need (``cwstab.compare.run.run_compare``, ``cwstab.compare.outputs``):
this package itself imports nothing, so the table and the CLI's help stay light.
"""
