# Two commands do all the set-up on a fresh machine (Python 3.11, git, make, pip):
#   make run    create .venv if missing, install, run the pipeline, print a summary
#   make test   same set-up, then the test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(abspath $(VENV))/bin
export PATH := $(BIN):$(PATH)
export PYTHONUNBUFFERED := 1

.PHONY: setup run test test-all bench ui screenshots params clean-data

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@echo "installing contactguard and its dependencies into $(VENV) (about 3 minutes on a fresh machine; pip lists each package)"
	$(BIN)/python -m pip install --progress-bar on -e '.[dev]'
	@touch $@

run: setup
	dvc repro
	contactguard summary

test: setup
	pytest -m "not slow"

test-all: setup
	pytest

bench: setup
	python benchmarks/run_all.py

ui: setup
	@python -m contactguard.tracking.runs
	mlflow ui --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000

# docs/screenshots/*.png from mlflow.db (after `make run`); needs a Chromium
# (Debian: apt-get install chromium), not part of `make test`
screenshots: setup
	python scripts/screenshots.py

params: setup
	contactguard config compose
