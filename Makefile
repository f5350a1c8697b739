# The two set-up commands of the README. Each creates the virtual environment it needs
# (.venv, rebuilt when pyproject.toml or the set of source files changes) and can be run
# again at any time.
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
SOURCES_LIST := $(VENV)/.sources

.PHONY: demo test lint bench browser fuzz FORCE

# The install is editable in setuptools' "strict" mode: the import name `trfc` maps the
# folders trfc_cli/, parsers/, reports/ and viewer/ (pyproject.toml), and strict mode builds
# that tree of links under build/, which mypy can follow. A new or removed source file
# changes $(SOURCES_LIST) and so reinstalls; edits to existing files need nothing.
$(SOURCES_LIST): FORCE
	@mkdir -p $(VENV)
	@find trfc_cli parsers reports viewer -name '*.py' -o -name py.typed | sort > $@.new
	@cmp -s $@.new $@ && rm $@.new || mv $@.new $@

$(STAMP): pyproject.toml $(SOURCES_LIST)
	test -x $(BIN)/python || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade pip
	rm -rf build/__editable__.*
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
	    -e '.[test]' --config-settings editable_mode=strict
	@# byte-compiled now: with PYTHONDONTWRITEBYTECODE set, every start would compile trfc anew
	$(BIN)/python -m compileall -q build/__editable__.*/trfc > /dev/null
	touch $(STAMP)

## demo: the main job on the bundled example (writes demo-output/)
demo: $(STAMP)
	$(BIN)/trfc demo demo-output --force

## test: lint, type check and the test suite (installs Chromium for the browser tests)
test: lint browser $(STAMP)
	$(BIN)/pytest

## browser: Debian's Chromium, which the report and dashboard tests drive through Playwright
browser:
	@test -x /usr/bin/chromium || { \
	    if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	    else \
	        echo "make test: the browser tests need /usr/bin/chromium: run 'sudo apt-get install chromium'" >&2; exit 1; \
	    fi; }

## bench: the benchmarks, each printing ratios against a baseline run on the same data
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[bench]" \
	    --config-settings editable_mode=strict
	$(BIN)/python -m benchmarks.bench_ingest
	$(BIN)/python -m benchmarks.bench_identify
	$(BIN)/python -m benchmarks.bench_friction
	$(BIN)/python -m benchmarks.bench_realistic
	$(BIN)/python -m benchmarks.bench_viewer
	$(BIN)/python -m benchmarks.bench_speed
	$(BIN)/python -m benchmarks.bench_batch
	$(BIN)/python -m benchmarks.bench_memory

## fuzz: the long fuzz campaign of the readers (100,000 inputs; tests/fuzz)
fuzz: $(STAMP)
	$(BIN)/python -m tests.fuzz --count 100000 --workers 2

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
