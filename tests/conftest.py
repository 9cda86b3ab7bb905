"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from daqp_helpers import DaqpObjects

from cwstab.export.c_build import find_daqp_sources

# The suite's longest tests: node id prefix → seconds, per test or, for tests sharing a module-scoped fixture
# (see _group), for all of them together: the CPU time (the test process's and its waited-for children's, by a
# per-test getrusage probe) in a `pytest -n 2 --nbmake --durations=150` of the whole suite on this 2-core machine
# (2026-12-20 08:02-08:42, load average 8-10), the tests changed after it re-measured alone (`-n 0`, 08:45-08:55;
# test_qp_daqp, test_tune's Dask test, test_behaviour_snapshot and test_imu_two_c again at 09:20).
# Only the ranking matters. Under xdist they start first, spread over the workers (see _longest_first). A stale
# or missing entry only costs balance.
HEAVY: dict[str, float] = {
    "tests/test_project.py::test_make_report_project_on_the_rig_end_to_end": 37.9,
    "tests/test_imu_c.py::": 32.9,
    "tests/test_report_target.py::": 26.2,
    "tests/test_cli_bare.py::test_bare_compare": 25.7,
    "tests/test_pipeline.py::": 24.1,
    "tests/test_wheel.py::": 23.2,
    "tests/test_outputs.py::test_sigterm_at_random_points_of_compare_leaves_a_complete_set": 18.4,
    "tests/test_report.py::": 17.6,
    "tests/test_readme_numbers.py::test_readme_table_and_model_equal_a_fresh_run": 17.0,
    "tests/test_imu_two_c.py::": 16.6,
    "tests/test_imu_c_pil.py::": 16.4,
    "tests/test_pil.py::": 15.1,
    "tests/test_c_equivalence.py::": 14.5,
    "tests/test_c_faults.py::": 12.2,
    "tests/test_sweep_dask.py::": 12.1,
    "tests/test_cli_bare.py::test_bare_limit": 11.9,
    "tests/test_limit_causal.py::": 10.4,
    "tests/test_sweep.py::": 9.9,
    "tests/test_imu_two.py::": 9.7,
    "tests/test_sweep_scheduler.py::test_a_scheduler_killed_mid_sweep": 9.4,
    "examples/quickstart.ipynb::quickstart.ipynb": 8.6,
    "tests/test_cli_bare.py::test_bare_sweep": 8.3,
    "tests/test_tune.py::test_dask_workers_share_the_storage": 7.5,
    "tests/test_pil_plant.py::test_pil_suite_on_the_rig_runs_the_rigs_steps": 7.5,
    "tests/test_behaviour_snapshot.py::test_the_default_comparison_and_the_sweep_are_unchanged": 7.3,
    "tests/test_behaviour_snapshot.py::test_make_reports_model_design_and_comparison_are_unchanged": 7.0,
    "tests/test_outputs_owned.py::": 6.3,
    "tests/test_paper.py::test_constrained_beats_clipped_unconstrained_where_the_limit_binds": 6.1,
    "tests/test_tune_report.py::test_compare_limit_and_report_sections": 6.1,
    "tests/test_c_compare.py::test_compare_design_c_runs_the_exported_c[constant]": 5.4,
    "tests/test_cli_identify.py::test_cli_rig_log_that_starts_at_the_step_with_lag": 5.2,
    "tests/test_gate_edges.py::": 4.9,
    "tests/test_limit.py::test_issue_numbers_on_the_nominal_wing[step_15lb-1.7-0.105]": 4.7,
    "tests/test_tune_storage.py::test_resume_after_a_kill_during_the_base_trial_scores_the_default": 4.5,
    "tests/test_identify_robust.py::test_log_that_starts_at_the_step_at_1khz_with_lag_and_quantisation": 4.4,
    "tests/test_safety_faults.py::test_step_15lb_with_nan_burst_and_spike[mpc_constrained-cvxpy]": 4.4,
    "tests/test_tune.py::test_cli_end_to_end_and_the_chosen_config": 4.4,
    "tests/test_scale_invariance.py::test_design_and_compare_are_invariant_under_time_and_torque_scaling": 4.3,
    "tests/test_c_qp_bound.py::test_sampled_iteration_bound_within_cap": 4.2,
    "tests/test_tune.py::test_two_processes_share_one_storage": 4.2,
    "tests/test_loop_realisation.py::test_the_60_comparison_loops_equal_the_hand_built_ones": 4.0,
    "tests/test_qp_daqp.py::test_daqp_agrees_with_cvxpy_on_every_step": 2.0,
}
SLOW_S = 3.0
"""The guess for a ``slow`` test not in HEAVY, s (any other test: 0)."""


def _estimate(members: list[pytest.Item], grouped: bool) -> float:
    """Seconds the tests ``members`` are expected to take: each HEAVY prefix they match once (its figure is
    for all the tests it names, fixture set-up included; a whole module's, ``path::``, only for a fixture
    group), ``SLOW_S`` for each other ``slow`` test."""
    matched: set[str] = set()
    total = 0.0
    for item in members:
        prefix = next((p for p in HEAVY if item.nodeid.startswith(p) and (grouped or not p.endswith("::"))), None)
        if prefix is None:
            total += SLOW_S if item.get_closest_marker("slow") else 0.0
        elif prefix not in matched:
            matched.add(prefix)
            total += HEAVY[prefix]
    return total


def _group(item: pytest.Item) -> str:
    """The tests that must stay on one worker: those of a module that share one of its module-scoped
    fixtures (built once per worker process), else the test alone."""
    info = getattr(item, "_fixtureinfo", None)
    for defs in info.name2fixturedefs.values() if info else ():
        if defs and defs[-1].scope in ("module", "package", "class"):
            return item.nodeid.split("::", 1)[0]
    return item.nodeid


def _longest_first(items: list[pytest.Item], workers: int) -> None:
    """Reorder ``items`` so each xdist worker starts with the long tests.

    ``--dist worksteal`` hands worker i the i-th of ``workers`` consecutive slices of the collection
    (sizes n // workers, ...) and later lets an idle worker steal from the tail of another's queue. The
    long tests (by :func:`_estimate`, kept in their fixture groups) are dealt longest first to the least
    loaded slice and put at its front; the other tests fill the slices in collection order.
    """
    groups: dict[str, list[pytest.Item]] = {}
    for item in items:
        groups.setdefault(_group(item), []).append(item)
    weight = {g: _estimate(members, "::" not in g) for g, members in groups.items()}
    heavy = sorted((g for g in groups if weight[g] > 0), key=lambda g: -weight[g])
    sizes, left = [], len(items)
    for i in range(workers):
        sizes.append(left // (workers - i))
        left -= sizes[-1]
    lanes: list[list[pytest.Item]] = [[] for _ in range(workers)]
    load = [0.0] * workers
    for g in heavy:
        fits = [i for i in range(workers) if len(lanes[i]) + len(groups[g]) <= sizes[i]]
        if not fits:
            return  # more long tests than a slice holds: keep the collection order
        i = min(fits, key=lambda j: load[j])
        lanes[i] += groups[g]
        load[i] += weight[g]
    chosen = {id(x) for lane in lanes for x in lane}
    rest = iter([x for x in items if id(x) not in chosen])
    for i in range(workers):
        lanes[i] += [next(rest) for _ in range(sizes[i] - len(lanes[i]))]
    items[:] = [x for lane in lanes for x in lane]


class _LongestFirst:
    """The ordering, last of the collection hooks: after ``-m``/``-k`` deselected what they do."""

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, config: pytest.Config, items: list[pytest.Item]) -> None:
        workers = int(getattr(config, "workerinput", {}).get("workercount", 1))
        if workers > 1:  # every xdist worker collects, and must collect the same order: this one is
            _longest_first(items, workers)


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(_LongestFirst(), "cwstab-longest-first")
    # The session and the processes it starts (xdist workers, `cwstab` subprocesses) write the .pyc files of
    # what they import, as under make (the Makefile unexports PYTHONDONTWRITEBYTECODE): the venv comes without
    # them, and each `cwstab` start would otherwise compile its imports again (about 3 s of CPU).
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    sys.dont_write_bytecode = False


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


@pytest.fixture(scope="session")
def daqp_objects(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> DaqpObjects:
    """The session's shared DAQP objects: under xdist in the workers' common base directory (pytest-xdist's
    documented pattern for a session fixture made once), else in this session's own."""
    base = tmp_path_factory.getbasetemp()
    return DaqpObjects(base.parent if hasattr(request.config, "workerinput") else base)
