# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Both create or reuse .venv, install requirements.txt and the package, then run.
.PHONY: all venv demo test lint docs test-core test-graph bench clean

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

$(STAMP): requirements.txt setup.py setup.cfg package.xml ruff.toml mypy.ini
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -c "import stepclimb_ros.sim.step_kernel"  # compiles the simulator's step once (Numba's cache)
	touch $(STAMP)

demo: $(STAMP)
	@echo "# stepclimb-experiment table2: the paper's experiment 1 on the simulated prototype"
	$(BIN)/stepclimb-experiment table2 --plots plots --json plots/table2.json
	@echo "# figures like the paper's Figs. 8-10 are in $(CURDIR)/plots/"

# ruff (ruff.toml) and mypy (mypy.ini: strict on core/ and sim/), the docs with warnings as
# errors (a broken link or a docstring Sphinx cannot read fails), then the suite.
test: lint docs
	$(BIN)/python -m pytest

# The docs tree (doc/: Sphinx, Markdown pages, the core's API from its docstrings).
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -q -b html doc doc/_build/html

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test-core: $(STAMP)
	$(BIN)/python -m pytest -m "not graph and not build"

bench: $(STAMP)
	$(BIN)/python bench/bench_reference.py
	$(BIN)/python bench/bench_estimator.py
	$(BIN)/python bench/bench_codec.py
	$(BIN)/python bench/bench_wheel_driver.py
	$(BIN)/python bench/bench_sim.py
	$(BIN)/python bench/bench_latency.py
	$(BIN)/python bench/bench_analyze.py
	$(BIN)/python bench/bench_bringup.py --duration 60   # doc/benchmarks.md's 10-minute figure: --duration 600

clean:
	rm -rf $(VENV) build install log .pytest_cache .hypothesis plots doc/_build
