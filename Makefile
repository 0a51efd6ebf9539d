# The two set-up commands of the README. Each creates the project's virtual environment (.venv) if needed, so they
# work where the system Python refuses pip ("externally managed"), installs what it needs into it (torch pinned to
# 2.13.0; `pip install torch==2.13.0` takes the CPU build where the package index serves it), and runs.
# PYTHON_BASE picks the interpreter that creates the venv; VENV its folder.
PYTHON_BASE ?= python3
VENV ?= .venv
PYTHON = $(VENV)/bin/python
PIP_INSTALL = $(PYTHON) -m pip install --quiet --disable-pip-version-check
ARGS ?=
# An index to take torch from first, e.g. TORCH_INDEX=https://download.pytorch.org/whl/cpu for the CPU-only wheel
# (on PyPI, torch 2.13.0 for Linux is the CUDA build). Empty: torch comes from the default index with the rest.
TORCH_INDEX ?=
INSTALL_TORCH = $(if $(TORCH_INDEX),$(PIP_INSTALL) torch==2.13.0 --index-url $(TORCH_INDEX),@true)

.PHONY: train smoke robot test test-all lint docs bench venv

$(PYTHON):
	@$(PYTHON_BASE) -m venv $(VENV) || { echo "error: '$(PYTHON_BASE) -m venv' failed; on Debian/Ubuntu install python3-venv (apt-get install python3-venv), or set PYTHON_BASE to another Python >= 3.10" >&2; exit 1; }

venv: $(PYTHON)

# Train the agent: the paper's default run (all curiosity, full vocabulary, 60,000 epochs). Extra Hydra
# overrides go in ARGS, e.g. `make train ARGS="preset=smoke"`.
train: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[train]"
	$(PYTHON) examples/train_cdd.py $(ARGS)

# The first thing to try: the smoke preset, a 20-epoch end-to-end run (outputs/smoke/seed0/; 26 s on the idle 2-core development machine).
smoke: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[train]"
	$(PYTHON) examples/train_cdd.py preset=smoke $(ARGS)

# Watch the robot shipped in the package (torchrl_cdd/pretrained) carry out a command, with no training: the video
# goes to the repository folder. ARGS replaces the default play arguments, e.g. ARGS='--split all --deterministic'.
ROBOT_ARGS = --command "push right red cone" --deterministic --seed 1
robot: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[train]"
	$(PYTHON) -m torchrl_cdd.play --pretrained $(or $(ARGS),$(ROBOT_ARGS))

# Run the default test suite (slow tests deselected) and the linters.
test: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[test]"
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .
	$(PYTHON) -m pytest -q $(ARGS)

# Everything, the slow tests included.
test-all: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[test]"
	$(PYTHON) -m pytest -q -m "slow or not slow" $(ARGS)

docs: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[test,docs]"
	$(PYTHON) -m sphinx -W --keep-going -b html docs docs/_build/html

# This machine's epoch time at one thread and at every core, the projected time of the paper's and the fast run,
# and its 1024² matmul rate (python -m torchrl_cdd.bench; 22 s on the idle 2-core development machine).
bench: $(PYTHON)
	$(INSTALL_TORCH)
	$(PIP_INSTALL) torch==2.13.0 -e ".[train]"
	$(PYTHON) -m torchrl_cdd.bench $(ARGS)
