"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cwstab.export.c_build import find_daqp_sources


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Markers that follow from what a test uses: the DAQP sources mean a C build (``c``), a Dask cluster
    in its name or source means ``dask`` (``make check`` leaves both out; ``make test`` runs everything)."""
    for item in items:
        fixtures = getattr(item, "fixturenames", ())
        if "daqp_src" in fixtures:
            item.add_marker(pytest.mark.c)
        if "dask" in item.name:
            item.add_marker(pytest.mark.dask)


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
