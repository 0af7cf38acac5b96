# Quick start: `make report` (the main job) and `make test`. Each creates .venv when missing,
# installs the pinned dependencies, and builds the native Pinocchio/CasADi component once.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
# Generated code and build products live here (ignored by git); keyed by content.
export OSPNN_CACHE_DIR ?= $(CURDIR)/.cache

.PHONY: setup report test bench clean-cache

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

setup: $(VENV)/.installed
	$(VENV)/bin/ospnn native

report: setup
	$(VENV)/bin/ospnn report

test: setup
	$(VENV)/bin/pytest

bench: setup
	$(VENV)/bin/ospnn bench

clean-cache:
	rm -rf $(OSPNN_CACHE_DIR)
