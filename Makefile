# The two set-up commands of the README. Each creates the virtual environment it needs
# (.venv, rebuilt when pyproject.toml changes) and can be run again at any time.
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

## demo: the main job on the bundled example (writes demo-output/)
demo: $(STAMP)
	$(BIN)/trfc demo demo-output --force

## test: lint, type check and the test suite
test: lint $(STAMP)
	$(BIN)/pytest

## bench: the benchmarks, each printing ratios against a baseline run on the same data
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[bench]"
	$(BIN)/python -m benchmarks.bench_ingest
	$(BIN)/python -m benchmarks.bench_identify
	$(BIN)/python -m benchmarks.bench_friction
	$(BIN)/python -m benchmarks.bench_viewer

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
