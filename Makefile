# The commands of cobot-ik. Each creates .venv (Python >= 3.11) if it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test bench peers lint docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Installed marker files: reinstall when pyproject.toml changes.
$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@ $(VENV)/.installed

$(VENV)/.installed-docs: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[docs]"
	touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/cobot-ik demo --out figures

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Two workers: most of the suite's time is XLA compilation, which runs on one core. Whole files
# go to one worker (--dist loadfile), so module fixtures are computed once, the longest files
# first (--no-loadscope-reorder keeps the order of tests/conftest.py).
test: lint
	$(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder

# The documentation site, from the docstrings, the pages of docs/ and the executed notebooks
# (not run again), into site/ (myst-nb puts the notebooks' outputs in jupyter_execute/). Every
# Sphinx warning is an error; -E reads every page anew, so that none of their warnings is skipped.
docs: $(VENV)/.installed-docs
	$(BIN)/sphinx-build -E -W --keep-going -b html docs site

# The benchmark suite: writes benchmarks/results.json, results.md and throughput.png (about
# 25 minutes on 2 cores; `$(BIN)/python benchmarks/run.py --quick` is a smoke run). With the
# dev extras: toppra, the retiming reference measured in the same run.
bench: $(VENV)/.installed-dev
	$(BIN)/python benchmarks/run.py

# The peer libraries (EAIK, TRAC-IK, pytorch-kinematics with the CPU torch) in a venv of their
# own, so that the test suite's stays lean; writes benchmarks/peers.json, which `make bench`
# puts into results.md.
PEERS := .venv-peers

$(PEERS)/.installed: pyproject.toml
	$(PYTHON) -m venv $(PEERS)
	$(PEERS)/bin/python -m pip install --quiet --upgrade pip
	$(PEERS)/bin/python -m pip install --quiet -e ".[peers]"
	touch $@

peers: $(PEERS)/.installed
	$(PEERS)/bin/python benchmarks/peers.py

clean:
	rm -rf $(VENV) $(PEERS) build src/*.egg-info .pytest_cache .ruff_cache
