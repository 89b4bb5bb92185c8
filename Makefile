# servo_backlash developer targets (GNU make, recipes for /bin/sh).
#
# `make demo` and `make test` work on a fresh clone: they create .venv, install the pinned
# dependencies (requirements-dev.txt) and the package itself (editable), then run. The install is
# redone only when a requirements file, setup.py or setup.cfg changes (stamp file in .venv).
# On Debian the venv needs the python3-venv package (apt-get install python3-venv).

SHELL := /bin/sh

ifeq ($(origin PYTHON),undefined)
PYTHON := $(if $(shell command -v python3.11 2>/dev/null),python3.11,python3)
endif

VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.servo_backlash-installed
PIP_PIN := pip==26.3
# Extra arguments for pytest, e.g. make test PYTEST_ARGS='-k plant -x'
PYTEST_ARGS ?=
PYTEST := $(BIN)/pytest -p no:cacheprovider

# Every ROS 2 process a target starts stays on this machine; the tests also pick a private
# ROS_DOMAIN_ID per test (test/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.DEFAULT_GOAL := help
.PHONY: help venv install demo test test-fast lint typecheck bench soak figures docs accuracy-tables clean distclean

help:
	@echo 'make venv       create .venv and install requirements-dev.txt + the package (editable)'
	@echo 'make demo       run servo-backlash demo'
	@echo 'make test       ruff check, mypy (package, bench, tests), pytest (all run; any failure fails)'
	@echo 'make test-fast  pytest without the tests that start ROS (-m "not ros"): while editing core'
	@echo 'make lint       ruff check'
	@echo 'make typecheck  mypy over the package, bench/ and test/ (one run per test folder)'
	@echo 'make bench      run every bench/bench_*.py in turn'
	@echo 'make soak       pytest -m soak (the long tests left out of make test)'
	@echo 'make figures    servo-backlash figures --out figures'
	@echo 'make docs       regenerate the parameter tables of docs/ros-interface.md and the'
	@echo '                accuracy tables of docs/verification.md (from bench/results/)'
	@echo 'make accuracy-tables  rerun bench_samples into bench/results/, then make docs'
	@echo 'make clean      remove build, cache and colcon output (keeps .venv and figures/)'
	@echo 'make distclean  clean, and remove .venv too'

# A fresh Debian has Python 3.11 without ensurepip: as root, install python3-venv and retry.
$(VENV)/pyvenv.cfg:
	@$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: '$(PYTHON) -m venv' failed; installing python3-venv with apt-get" >&2; \
	    apt-get update -qq && apt-get install -y -qq python3-venv && $(PYTHON) -m venv $(VENV); \
	  else false; fi; } || { rm -rf $(VENV); \
	  echo "make: '$(PYTHON) -m venv' failed (on Debian: apt-get install python3-venv)" >&2; \
	  exit 1; }

$(STAMP): $(VENV)/pyvenv.cfg requirements.txt requirements-dev.txt setup.py setup.cfg
	$(BIN)/python -m pip install --upgrade '$(PIP_PIN)'
	$(BIN)/python -m pip install -r requirements-dev.txt
	$(BIN)/python -m pip install --no-deps --no-build-isolation -e .
	@touch $@

venv install: $(STAMP)

demo: $(STAMP)
	$(BIN)/servo-backlash demo

# mypy, one run per group: the test folders have no __init__.py and share basenames
# (test/core/test_simulate.py, test/cli/test_simulate.py); test/nodes imports recording_samples.
# Every test folder, and each top-level test file alone (test_packaging imports
# test.test_layout, which mypy would see under two names in one run).
MYPY_GROUPS := servo_backlash bench $(patsubst %/,%,$(sort $(dir $(wildcard test/*/*.py)))) \
	$(wildcard test/*.py)
MYPY_RUN = ok=yes; for group in $(MYPY_GROUPS); do \
	  echo "== mypy $$group"; $(BIN)/mypy $$group || ok=''; \
	done; [ -n "$$ok" ]

test: $(STAMP)
	@failed=''; \
	echo '== ruff check'; $(BIN)/ruff check . || failed="$$failed ruff"; \
	{ $(MYPY_RUN); } || failed="$$failed mypy"; \
	echo '== pytest'; $(PYTEST) $(PYTEST_ARGS) || failed="$$failed pytest(exit $$?)"; \
	if [ -n "$$failed" ]; then echo "make test: FAILED:$$failed" >&2; exit 1; fi; \
	echo 'make test: ruff, mypy and pytest passed'

# The tests that start no ROS participant (core, recording, CLI without nodes): seconds, not
# minutes. A -m here replaces addopts' 'not soak', so both terms are given.
test-fast: $(STAMP)
	$(PYTEST) -m 'not ros and not soak' $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

typecheck: $(STAMP)
	@$(MYPY_RUN)

bench: $(STAMP)
	@found=''; for script in bench/bench_*.py; do \
	  [ -f "$$script" ] || continue; found=yes; \
	  module=bench.$$(basename "$$script" .py); \
	  echo "== $(BIN)/python -m $$module"; \
	  $(BIN)/python -m "$$module" || exit 1; \
	done; \
	if [ -z "$$found" ]; then echo 'make bench: no bench/bench_*.py to run' >&2; exit 1; fi

soak: $(STAMP)
	$(PYTEST) -m soak $(PYTEST_ARGS)

figures: $(STAMP)
	$(BIN)/servo-backlash figures --out figures

# Regenerate the parameter tables of docs/ros-interface.md from nodes/parameters.py, and the
# accuracy tables of docs/verification.md from bench_samples' stored output (bench/results/).
docs: $(STAMP)
	$(BIN)/python -m servo_backlash.nodes.param_docs --update docs/ros-interface.md
	$(BIN)/python -m bench.accuracy_tables --update docs/verification.md

# Rerun bench_samples for each accuracy table (about 2 min) and store its output.
accuracy-tables: $(STAMP)
	$(BIN)/python -m bench.accuracy_tables --run --update docs/verification.md

clean:
	rm -rf build install log *.egg-info .pytest_cache .mypy_cache .ruff_cache .hypothesis
	find . -path ./$(VENV) -prune -o -type d -name __pycache__ -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
