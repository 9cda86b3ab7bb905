"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cwstab.export.c_build import find_daqp_sources


@pytest.fixture(scope="session")
def daqp_src() -> Path:
    """DAQP's C sources (``make daqp``); a skip on a developer machine without them, a failure in CI."""
    found = find_daqp_sources()
    if found is None:
        msg = "DAQP C sources missing: run `make daqp` (or set CWSTAB_DAQP_SRC)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return found
