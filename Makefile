# cwstab: the two commands a new user needs are `make report` and `make test`.
# Both create .venv themselves and install exactly uv.lock into it (hash-checked).
SHELL := /bin/bash
PYTHON ?= python3
# make test-latest: the newest releases pyproject.toml allows, in their own venv (never CI's).
ifeq ($(LATEST),1)
VENV := .venv-latest
else
VENV := .venv
endif
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# uv, hash-pinned (mk/uv-requirements.txt), bootstrapped with the machine's Python into build/uv.
UV_VENV := build/uv
UV := $(UV_VENV)/bin/uv
# Never download a Python: the machine's $(PYTHON) is the interpreter of every venv.
export UV_PYTHON_DOWNLOADS := never
# Every process make starts writes the .pyc files of what it imports (the venv's and cwstab's own), once: a
# machine with PYTHONDONTWRITEBYTECODE=1 would otherwise compile them again in each of the suite's hundreds
# of `cwstab` subprocesses (tests/conftest.py does the same for a bare `.venv/bin/pytest`).
unexport PYTHONDONTWRITEBYTECODE
# Extra prerequisites of the test run (e.g. third-party C sources), appended by mk/*.mk.
TEST_PREREQS :=
# pytest's worker count: both cores by default (`make test PYTEST_WORKERS=0` runs serially).
PYTEST_WORKERS ?= auto

.PHONY: all venv test check lint typecheck pytest bench clean lock test-latest

all: report

$(UV): mk/uv-requirements.txt
	rm -rf $(UV_VENV)
	$(PYTHON) -m venv $(UV_VENV)
	$(UV_VENV)/bin/pip install --quiet --disable-pip-version-check --no-deps --require-hashes -r mk/uv-requirements.txt
	touch $@

# The .pyc files of what the CLI imports, written once at set-up: a bare `.venv/bin/cwstab` in a shell with
# PYTHONDONTWRITEBYTECODE=1 would otherwise compile them again at every start (measured 2026-12-20 in a clean
# clone at load 8: make venv 18.7 s wall with it; then `cwstab compare --scenario cosine_gust --controller pid`
# 2.2 s of CPU in such a shell, where without it every start cost about 6 s).
WARM_IMPORTS := import cwstab.cli, numpy, scipy.signal, scipy.optimize, control, cvxpy, pandas, matplotlib.pyplot, \
	dask.distributed, optuna, pyulog, pyarrow.parquet, threadpoolctl
# The lock is what gets installed: `uv sync --locked` refuses a uv.lock that no longer matches
# pyproject.toml (run `make lock`) and removes whatever the lock does not list. No --compile-bytecode: it
# compiles all 9333 modules of the venv (uv sync 43 s of CPU, 81 s wall on the shared 2-core machine,
# against 0.7 s CPU without it); the first import writes the .pyc of the ~2300 modules cwstab, its tests and
# their tools use (13 s CPU the first time, 4 s after; measured 2026-12-20). Without .pyc files at all every
# start compiled its imports again (`cwstab compare --scenario cosine_gust --controller pid`: 6.1 s of CPU
# without them, 2.9 s with them, 2026-12-19): hence the unexport above.
$(STAMP): pyproject.toml uv.lock | $(UV)
ifeq ($(LATEST),1)
	rm -rf $(VENV)
	$(UV) venv --quiet --python $(PYTHON) $(VENV)
	VIRTUAL_ENV=$(abspath $(VENV)) $(UV) pip install --quiet --upgrade --resolution highest -e '.[dev]'
else
	UV_PROJECT_ENVIRONMENT=$(VENV) $(UV) sync --quiet --locked --extra dev --python $(PYTHON)
endif
	$(BIN)/python -m compileall -q cwstab
	MPLBACKEND=Agg $(BIN)/python -c "$(WARM_IMPORTS)"
	touch $(STAMP)

# Refresh uv.lock after a change of pyproject.toml (or to take newer releases: `make lock UPGRADE=1`).
lock: | $(UV)
	$(UV) lock --python $(PYTHON) $(if $(UPGRADE),--upgrade)

# The suite against the newest allowed releases, so an upstream break shows here before a lock refresh.
test-latest:
	$(MAKE) test LATEST=1

venv: $(STAMP)

# Feature makefiles: the report pipeline, the firmware/C export, ...
include $(sort $(wildcard mk/*.mk))

lint: $(STAMP)
	$(BIN)/ruff check cwstab tests bench
	$(BIN)/ruff format --check cwstab tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

# worksteal: a worker that runs out of tests takes queued ones from the other, so the suite's few long tests
# do not leave one core idle at the end.
PYTEST_DIST = $(if $(filter 0,$(PYTEST_WORKERS)),,--dist worksteal)

# --nbmake over the testpaths (tests, examples): the suite plus examples/*.ipynb, each notebook one pytest item
# (run by nbmake in a fresh kernel; tests/test_examples.py refuses a committed notebook with outputs). No path
# arguments, so tests/test_readme_numbers.py knows the session is the whole suite the README counts.
pytest: $(STAMP) $(TEST_PREREQS)
	$(BIN)/pytest -q -n $(PYTEST_WORKERS) $(PYTEST_DIST) --nbmake

# lint and types run beside the suite (each target's output is printed whole when it ends; the suite's
# closing line comes last); any failure fails make test.
test: | $(STAMP)
	@$(MAKE) --no-print-directory --output-sync=target -j3 lint typecheck pytest

# The edit-test loop (< 1 min): lint, types and the unit tests that are neither slow nor build C.
check: lint typecheck
	$(BIN)/pytest -q -n $(PYTEST_WORKERS) $(PYTEST_DIST) -m "not slow and not c and not pil and not dask"

bench: $(STAMP) $(TEST_PREREQS)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf build .venv .venv-latest dist
	find reports -mindepth 1 ! -name .gitkeep -exec rm -rf {} +
