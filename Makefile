# transitnet: the two commands are `make demo` (main job on Bloomington) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Datasets: use a local copy when one is next to the checkout, else the registry downloads them.
TRANSITNET_DATA ?= $(if $(wildcard ../shared/datasets),$(abspath ../shared/datasets),)
export TRANSITNET_DATA
# One torch thread per process (2-core machines; see BENCHMARKS.md).
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: install demo test test-slow bench clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

demo: install
	$(BIN)/transitnet demo

test: install
	$(BIN)/python -m pytest -q

test-slow: install
	$(BIN)/python -m pytest -q -m slow

bench: install
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
