"""The C tests' shared DAQP build (the ``daqp_objects`` session fixture of tests/conftest.py)."""

from __future__ import annotations

import contextlib
import fcntl
from collections.abc import Iterator
from pathlib import Path


class DaqpObjects:
    """DAQP's compiled objects, one build per flag set for the whole session (every xdist worker).

    ``with daqp_objects.lock() as cache: compile_shared(..., daqp_cache=cache)``: the builds that fill or read
    the shared directory take turns (an exclusive ``flock``), so no build links another's half-written object.
    DAQP's build for one flag set (-O2, -fPIC, float) takes 1.7 s of CPU; the C tests ask for one of six sets.
    """

    def __init__(self, root: Path) -> None:
        self.cache = root / "daqp-obj"
        self._lock = root / "daqp-obj.lock"

    @contextlib.contextmanager
    def lock(self) -> Iterator[Path]:
        """Hold the session's DAQP build lock; yields the shared cache directory (``daqp_cache=``)."""
        with self._lock.open("a") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield self.cache
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)
