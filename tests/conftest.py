"""Fixtures shared by several test modules."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cwstab.export.c_build import find_daqp_sources

# The suite's longest tests: node id prefix → seconds (setup + call) in a `make test` with --durations=0 on
# this 2-core machine at load average 10-14 (2026-12-20 03:00, 37 min; only the ranking matters), per test or,
# for tests sharing a module-scoped fixture (see _group), for all of them together. Under xdist they start
# first, spread over the workers (see _longest_first). A stale or missing entry only costs balance.
HEAVY: dict[str, float] = {
    "tests/test_project.py::test_make_report_project_on_the_rig_end_to_end": 221.0,
    "tests/test_qp_daqp.py::test_daqp_agrees_with_cvxpy_on_every_step": 213.0,
    "tests/test_pipeline.py::": 208.0,
    "tests/test_report_target.py::": 158.0,
    "tests/test_outputs.py::test_sigterm_at_random_points_of_compare_leaves_a_complete_set": 140.0,  # 239 at 20 kills
    "tests/test_c_equivalence.py::": 128.0,
    "tests/test_gate_edges.py::": 114.0,
    "tests/test_cli_bare.py::test_bare_compare": 107.0,
    "tests/test_limit_causal.py::test_cli_writes_the_causal_table": 100.0,
    "tests/test_outputs_make.py::test_model_step_runs_for_real_on_hostile_names": 90.0,
    "tests/test_readme_numbers.py::test_readme_table_and_model_equal_a_fresh_run": 80.0,
    "tests/test_wheel.py::test_installed_": 76.0,
    "tests/test_pil.py::": 74.0,
    "tests/test_c_faults.py::": 72.0,
    "tests/test_cli_bare.py::test_bare_sweep": 63.0,
    "tests/test_cli_bare.py::test_bare_limit": 59.0,
    "tests/test_limit.py::": 51.0,
    "tests/test_ranges.py::test_limit_with_tau_max_1e20_solves_like_an_inactive_bound": 47.0,
    "tests/test_limit_causal.py::test_the_default_design_is_inside_the_problem": 32.0,
    "tests/test_tune_storage.py::test_tampered_trials_are_refused_at_open": 40.0,
    "tests/test_fuzz_design.py::test_a_mutated_resealed_design_json_loads_in_range_or_fails_cleanly": 36.0,
    "tests/test_paper.py::test_constrained_beats_clipped_unconstrained_where_the_limit_binds": 34.0,
    "tests/test_sweep_dask.py::test_local_cluster_and_a_killed_worker_give_the_local_result": 34.0,
    "tests/test_api.py::test_identified_model_designs_as_its_model_toml": 32.0,
    "tests/test_pil_plant.py::test_pil_suite_on_the_rig_runs_the_rigs_steps": 32.0,
    "tests/test_sweep_dask.py::test_cli_sweep_on_a_separate_scheduler_and_worker": 31.0,
    "tests/test_safety_faults.py::test_step_15lb_with_nan_burst_and_spike[mpc_constrained-cvxpy]": 29.0,
    "tests/test_compare_parallel.py::test_no_worker_outlives_cwstab_compare": 27.0,
    "tests/test_c_compare.py::test_compare_design_c_runs_the_exported_c": 28.0,
    "tests/test_plant.py::test_motor_plant_matches_solve_ivp": 28.0,
    "tests/test_cli_identify.py::test_cli_rig_log_that_starts_at_the_step_with_lag": 27.0,
    "tests/test_c_qp_bound.py::test_sampled_iteration_bound_within_cap": 26.0,
    "tests/test_identify_data.py::test_intervals_cover_the_best_linear_fit_under_model_error": 25.0,
    "tests/test_tune_storage.py::test_resume_after_a_kill_during_the_base_trial_scores_the_default": 25.0,
    "tests/test_fuzz_c_qp.py::": 24.0,
    "tests/test_scale_invariance.py::test_design_and_compare_are_invariant_under_time_and_torque_scaling": 24.0,
    "tests/test_design_defaults.py::test_rig_speed_up_settles_a_half_tau_max_step_faster": 23.0,
    "tests/test_loop_realisation.py::test_the_60_comparison_loops_equal_the_hand_built_ones": 22.0,
    "tests/test_tune_storage.py::test_no_worker_outlives_tune": 22.0,
    "tests/test_sweep_scheduler.py::test_a_scheduler_killed_mid_sweep": 22.0,
    "tests/test_tune_report.py::test_compare_limit_and_report_sections": 22.0,
    "tests/test_sweep_signals.py::test_sweep_stopped_by_a_signal": 20.0,
    "examples/quickstart.ipynb::quickstart.ipynb": 20.0,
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
