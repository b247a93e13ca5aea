# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Both create or reuse .venv, install requirements.txt and the package, then run.
.PHONY: all venv demo test test-core test-graph bench clean

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# DDS stays on this host: localhost discovery, shared-memory transport, a domain of this run's own.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export FASTDDS_BUILTIN_TRANSPORTS := SHM
export ROS_DOMAIN_ID ?= $(shell expr $$$$ % 100 + 100)

all: test

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	@echo "# stepclimb-reference: the prototype's wheel references with the front link climbing"
	$(BIN)/stepclimb-reference --params config/stepclimb.yaml --mode fixed --vx 0.25 \
		--set front_pitch=0.35 --set front_pitch_rate=0.8
	$(BIN)/stepclimb-reference --params config/stepclimb.yaml --mode configuration --vx 0.25 \
		--set front_pitch=0.35 --set front_pitch_rate=0.8

test: $(STAMP)
	$(BIN)/python -m pytest

test-core: $(STAMP)
	$(BIN)/python -m pytest -m "not graph and not build"

bench: $(STAMP)
	$(BIN)/python bench/bench_reference.py
	$(BIN)/python bench/bench_wheel_driver.py

clean:
	rm -rf $(VENV) build install log .pytest_cache .hypothesis
