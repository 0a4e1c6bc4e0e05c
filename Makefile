# flexid: everything a fresh machine needs is created by these targets.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-test

.PHONY: demo test bench datasets reports docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q -e '.[test,dask]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/flexid demo

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

datasets: $(STAMP)
	$(BIN)/flexid datasets build

reports: $(STAMP)
	$(BIN)/flexid batch reports/all.toml

docs: $(STAMP)
	$(BIN)/python -m cli.gendocs > docs/cli.md

clean:
	rm -rf $(VENV) reports/_build .pytest_cache
