# flexid: everything a fresh machine needs is created by these targets.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-test
# exact versions of every dependency (core, test, dask, plot and parquet extras, and the build tools), made
# from pyproject.toml's ranges by `make lock`; demo, test, bench and CI install from it
LOCK := requirements.lock
UV := uv==0.13.15

.PHONY: demo test test-latest lock bench datasets reports docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): $(BIN)/python $(LOCK) pyproject.toml
	$(BIN)/python -m pip install -q -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

# regenerate the lock from pyproject.toml (newest versions the ranges allow, today)
lock:
	$(PY) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q '$(UV)'
	.venv-lock/bin/uv pip compile pyproject.toml requirements-build.in --extra test --extra dask --extra plot --extra parquet \
	    --universal --python-version 3.11 -o $(LOCK)
	.venv-lock/bin/python .ci/lock_inputs.py >> $(LOCK)
	rm -rf .venv-lock

# the suite on the newest versions pyproject.toml allows, in a venv of its own (.venv-latest):
# the way to find out what a new release of a dependency breaks; CI does not run it
test-latest:
	rm -rf .venv-latest
	$(PY) -m venv .venv-latest
	.venv-latest/bin/python -m pip install -q --upgrade pip
	.venv-latest/bin/python -m pip install -q --upgrade --upgrade-strategy eager -e '.[test,dask]'
	.venv-latest/bin/python -m pip list --format=freeze > .venv-latest/versions.txt
	.venv-latest/bin/python -m pytest

demo: $(STAMP)
	$(BIN)/flexid demo

test: $(STAMP)
	$(BIN)/python -m pytest

# the streaming benchmark at the issue's size (1e8 samples, 1.6 GB of signals in a temporary file)
FLEXID_BENCH_STREAM_N ?= 1e8
bench: $(STAMP)
	FLEXID_BENCH_STREAM_N=$(FLEXID_BENCH_STREAM_N) $(BIN)/python benchmarks/run.py

datasets: $(STAMP)
	$(BIN)/flexid datasets build

reports: $(STAMP)
	$(BIN)/flexid batch reports/all.toml

docs: $(STAMP)
	$(BIN)/python -m cli.gendocs > docs/cli.md

clean:
	rm -rf $(VENV) .venv-latest .venv-lock reports/_build .pytest_cache
