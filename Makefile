# The two set-up commands of the README. Each installs what it needs (torch pinned to the CPU build on disk).
PYTHON ?= python3
PIP_INSTALL = $(PYTHON) -m pip install --quiet --disable-pip-version-check
ARGS ?=

.PHONY: train test test-all lint docs bench

# Train the agent: the paper's default run (all curiosity, full vocabulary, 60,000 epochs). Extra Hydra
# overrides go in ARGS, e.g. `make train ARGS="preset=smoke"`.
train:
	$(PIP_INSTALL) torch==2.13.0 -e ".[train]"
	$(PYTHON) examples/train_cdd.py $(ARGS)

# Run the default test suite (slow tests deselected) and the linters.
test:
	$(PIP_INSTALL) torch==2.13.0 -e ".[test]"
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .
	$(PYTHON) -m pytest -q $(ARGS)

# Everything, the slow tests included.
test-all:
	$(PIP_INSTALL) torch==2.13.0 -e ".[test]"
	$(PYTHON) -m pytest -q -m "slow or not slow" $(ARGS)

docs:
	$(PIP_INSTALL) torch==2.13.0 -e ".[test,docs]"
	$(PYTHON) -m sphinx -b html docs docs/_build/html

bench:
	$(PYTHON) benchmarks/env_speed.py
	$(PYTHON) benchmarks/model_speed.py
	$(PYTHON) benchmarks/epoch_speed.py
