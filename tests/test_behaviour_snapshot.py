"""What ``make report``, ``cwstab compare`` (C path included) and the 2000-sample sweep compute equals the golden.

The golden (``tests/reference/behaviour_golden.json``) was written by ``tests/reference/behaviour_snapshot.py
--golden`` at commit aa1b58d, before issue 18's move; these tests recompute a selection of it with the
current code (the script's quick selection: every run but the cvxpy constrained MPC's on one scenario, the C path's
every run, the sweep's ``step_30lb`` groups) and compare to 1e-12 relative to each array's largest magnitude
(a scalar's own), with an absolute floor of 1e-300 so an exact zero must stay zero. The whole golden:
``python tests/reference/behaviour_snapshot.py --check`` (≈ 70 s of CPU).
"""

from __future__ import annotations

import fcntl
import tempfile
from pathlib import Path
from types import ModuleType

import pytest
from module_helpers import load_module

ROOT = Path(__file__).resolve().parents[1]


def _snapshot() -> ModuleType:
    return load_module(ROOT / "tests" / "reference" / "behaviour_snapshot.py")


@pytest.fixture(scope="session")
def prepared(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> Path:
    """The pinned config, model.toml and design, made once for the session (every xdist worker: in their common
    base directory, under a lock, as tests/daqp_helpers.py's DAQP build) and read only by the tests."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if hasattr(request.config, "workerinput") else base
    done = root / "behaviour-prepared"
    with (root / "behaviour-prepared.lock").open("a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            if not done.is_dir():
                stage = Path(tempfile.mkdtemp(prefix=".behaviour-prepared-", dir=root))
                _snapshot().prepare(stage)
                stage.rename(done)  # complete or absent: a test never reads a half-made one
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
    return done


def _check(parts: tuple[str, ...], least: int, prepared: Path) -> None:
    """Recompute ``parts`` (the quick selection), compare with the golden; at least ``least`` fingerprints."""
    snap = _snapshot()
    new = snap.compute(parts, quick=True, prepared=prepared)
    n = len(new["arrays"]) + len(new["scalars"])
    assert n >= least, f"only {n} fingerprints recomputed"
    assert snap.compare(new, snap.read_golden()) == []


@pytest.mark.slow
def test_make_reports_model_design_and_comparison_are_unchanged(prepared: Path) -> None:
    """model.toml, design.json and make report's ``compare --design --limit`` (every run but 6 cvxpy QP runs)."""
    _check(("identify", "design", "report"), 700, prepared)


@pytest.mark.slow
def test_the_default_comparison_and_the_sweep_are_unchanged(prepared: Path) -> None:
    """The default ``cwstab compare`` (all scenarios and controllers, the QP by cvxpy on step_30lb), the sweep."""
    _check(("compare", "sweep"), 500, prepared)


@pytest.mark.c
@pytest.mark.slow
def test_the_c_path_is_unchanged(daqp_src: Path, prepared: Path) -> None:
    """``cwstab compare --design --c``: the compiled C MPCs on every scenario (DAQP's sources: ``make daqp``)."""
    assert daqp_src.is_dir()
    _check(("c",), 200, prepared)


def test_the_golden_catches_a_gain_moved_by_1e_10(tmp_path: Path) -> None:
    """The default comparison's PID run moves beyond the tolerance when Kp moves by 1e-10 relative (not vacuous)."""
    from cwstab.steps.compare import CompareRequest, compare_step

    snap = _snapshot()
    golden = snap.read_golden()
    for kp, differs in ((3200.0, False), (3200.0 * (1 + 1e-10), True)):
        config = snap.write_config(tmp_path / "pinned.toml", {"pid": {"Kp": kp}})
        req = CompareRequest(config=config, scenarios=["step_15lb"], controllers=["pid"], workers=1)
        new = snap.empty()
        snap.add_compare(new, "compare", compare_step(req).result)
        bad = snap.compare(new, golden)
        assert len(new["arrays"]) >= 8
        assert bool(bad) is differs, bad
