"""Verification of an exported design: the C through ctypes, the QP iteration bound, the PIL, the target figures.

:mod:`cwstab.export` generates the code from a design and nothing else; this floor runs it in closed
loop (through :mod:`cwstab.simulate` and :mod:`cwstab.controllers`) and measures it.
"""
