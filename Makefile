# cwstab: the two commands a new user needs are `make report` and `make test`.
# Both create .venv themselves and install the project into it.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Extra prerequisites of the test run (e.g. third-party C sources), appended by mk/*.mk.
TEST_PREREQS :=

.PHONY: all venv test lint typecheck pytest bench clean

all: report

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

# Feature makefiles: the report pipeline, the firmware/C export, ...
include $(sort $(wildcard mk/*.mk))

lint: $(STAMP)
	$(BIN)/ruff check cwstab tests bench
	$(BIN)/ruff format --check cwstab tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: $(STAMP) $(TEST_PREREQS)
	$(BIN)/pytest -q

test: lint typecheck pytest

bench: $(STAMP) $(TEST_PREREQS)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf build $(VENV)
	find reports -mindepth 1 ! -name .gitkeep -exec rm -rf {} +
