# lsdp-studio: every target bootstraps .venv from pyproject.toml itself.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# make test runs the suite on this many worker processes (pytest-xdist; 1 = in one process).
PYTEST_WORKERS ?= 2

.PHONY: venv run test bench clean

venv: $(STAMP)

# The stamp is written only after a complete install, so an interrupted run
# is simply redone; a broken half-made venv (no python inside) is recreated.
$(STAMP): pyproject.toml
	@if [ ! -x $(PY) ]; then rm -rf $(VENV); $(PYTHON) -m venv $(VENV); fi
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,bench]'
	@touch $(STAMP)

run: venv
	$(VENV)/bin/lsdp serve

test: venv
	$(PY) -m pytest -q -n $(PYTEST_WORKERS)

bench: venv
	HYPOTHESIS_PROFILE=bench $(PY) -m pytest -q -s tests/benchmarks -o python_files='bench_*.py test_*.py' -p no:cacheprovider

clean:
	rm -rf $(VENV) build *.egg-info
