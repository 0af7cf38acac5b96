# Quick start: `make report` (the main job) and `make test`. Each creates .venv when missing,
# installs the pinned dependencies, and builds the native Pinocchio/CasADi component once.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
# Generated code and build products go to ospnn's one cache folder, the same for make and for
# ospnn run by hand: $OSPNN_CACHE_DIR, else $XDG_CACHE_HOME/ospnn, else ~/.cache/ospnn
# (`ospnn cache` prints it). The report goes to out/report/ospnn-report.pdf here.

.PHONY: setup report test bench docs cache clean-cache

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,docs]'
	touch $@

setup: $(VENV)/.installed
	$(VENV)/bin/ospnn native

report: setup
	$(VENV)/bin/ospnn report

test: setup
	$(VENV)/bin/pytest

bench: setup
	$(VENV)/bin/ospnn bench

# The documentation site, into docs/_build/html/ (ignored): the user guide, the API reference from
# the docstrings and the gallery, whose examples run now. Warnings are errors. See docs/README.md.
docs: setup
	$(VENV)/bin/sphinx-build -b html -W --keep-going -q docs docs/_build/html
	@echo "docs: open docs/_build/html/index.html"

cache: $(VENV)/.installed
	$(VENV)/bin/ospnn cache

# removes the folder ospnn itself uses (asked from Python, so it honours the same variables)
clean-cache:
	@dir="$$($(PY) -c 'from ospnn.core.cache import cache_root; print(cache_root())')" && \
	test -n "$$dir" && echo "rm -rf $$dir" && rm -rf "$$dir"
