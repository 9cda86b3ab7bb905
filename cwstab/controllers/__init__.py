"""Controllers behind one interface: ``reset()`` and ``step(y) -> τ``."""
