# The three commands of cobot-ik. Each creates .venv (Python >= 3.11) if it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test bench lint clean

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

demo: $(VENV)/.installed
	$(BIN)/cobot-ik demo --out figures

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Two workers: most of the suite's time is XLA compilation, which runs on one core. Whole files
# go to one worker (--dist loadfile), so module fixtures are computed once.
test: lint
	$(BIN)/python -m pytest -n 2 --dist loadfile

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/analytic_ik.py
	$(BIN)/python benchmarks/tracking.py
	$(BIN)/python benchmarks/swivel.py

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .ruff_cache
