"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cwstab.export.c_build import find_daqp_sources

# The suite's longest tests (node id prefix → seconds of a --durations run on a loaded 2-core machine, 2026-12-20;
# only the ranking matters): per test, or for all the tests of one fixture group it names (see _group).
# Under xdist they start first, spread over the workers (see _longest_first).
HEAVY: dict[str, float] = {
    "tests/test_project.py::test_make_report_project_on_the_rig_end_to_end": 177.0,
    "tests/test_wheel.py::test_installed_": 188.0,
    "tests/test_cli_bare.py::test_bare_sweep": 90.0,
    "tests/test_readme_numbers.py::test_readme_table_and_model_equal_a_fresh_run": 88.0,
    "tests/test_limit_causal.py::test_cli_writes_the_causal_table": 90.0,
    "tests/test_report_target.py::": 130.0,
    "tests/test_qp_daqp.py::test_daqp_agrees_with_cvxpy_on_every_step": 62.0,
    "tests/test_sweep_scheduler.py::test_a_scheduler_killed_mid_sweep": 62.0,
    "tests/test_limit_causal.py::test_the_default_design_is_inside_the_problem": 38.0,
    "tests/test_tune_storage.py::test_no_worker_outlives_tune": 36.0,
    "tests/test_tune_report.py::test_compare_limit_and_report_sections": 42.0,
    "tests/test_tune.py::test_dask_workers_share_the_storage": 36.0,
    "tests/test_loop_realisation.py::test_the_60_comparison_loops_equal_the_hand_built_ones": 35.0,
    "tests/test_tune_storage.py::test_resume_after_a_kill_during_the_base_trial_scores_the_default": 35.0,
    "tests/test_sweep_signals.py::": 32.0,
    "tests/test_outputs.py::test_sigterm_at_random_points_of_compare_leaves_a_complete_set": 31.0,
    "tests/test_tune_storage.py::test_tampered_trials_are_refused_at_open": 40.0,
    "tests/test_tune.py::test_two_processes_share_one_storage": 30.0,
    "tests/test_cli_bare.py::test_bare_compare": 29.0,
    "tests/test_gate_edges.py::test_edge_readings_on_the_target": 26.0,
    "tests/test_tune.py::test_the_wind_model_is_searched_as_a_structure": 26.0,
    "tests/test_tune.py::test_cli_end_to_end_and_the_chosen_config": 26.0,
    "tests/test_report.py::test_torque_study_is_reported_when_the_comparison_ran_it": 26.0,
    "tests/test_sweep_dask.py::test_cli_sweep_on_a_separate_scheduler_and_worker": 23.0,
    "tests/test_tune.py::test_resume_continues_the_study": 22.0,
    "tests/test_tune.py::test_seeded_runs_repeat": 22.0,
    "tests/test_report.py::test_mcu_footprint_is_reported_when_the_firmware_build_ran": 22.0,
    "examples/quickstart.ipynb::": 21.0,
    "tests/test_identify_data.py::test_intervals_cover_the_best_linear_fit_under_model_error": 20.0,
}
SLOW_S = 3.0
"""The guess for a ``slow`` test not in HEAVY, s (any other test: 0)."""


def _estimate(members: list[pytest.Item]) -> float:
    """Seconds the tests ``members`` are expected to take: each HEAVY prefix they match once (its figure is
    for all the tests it names, fixture set-up included), ``SLOW_S`` for each other ``slow`` test."""
    matched: set[str] = set()
    total = 0.0
    for item in members:
        prefix = next((p for p in HEAVY if item.nodeid.startswith(p)), None)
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
    weight = {g: _estimate(members) for g, members in groups.items()}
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
