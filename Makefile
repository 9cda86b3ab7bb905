# cwstab: the two commands a new user needs are `make report` and `make test`.
# Both create .venv themselves and install the project into it.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all venv test lint typecheck pytest report bench clean

all: report

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check cwstab tests bench
	$(BIN)/ruff format --check cwstab tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: $(STAMP)
	$(BIN)/pytest -q

test: lint typecheck pytest

report: $(STAMP)
	$(BIN)/cwstab compare --out reports

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf build reports/* $(VENV)
