# Two commands do everything on a fresh machine:
#   make repro   set up, then run the main job (dvc repro of the default preset)
#   make test    set up, then lint and run the test suite (what CI runs)
SHELL := /bin/bash
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
PYTHON ?= $(shell for c in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3; do "$$c" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null && { echo "$$c"; break; }; done)

export MUJOCO_GL ?= egl
export DVC_NO_ANALYTICS := 1
export MLFLOW_DISABLE_TELEMETRY := true
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: setup system-deps repro demo params test test-all lint format bench clean

setup: $(STAMP)

system-deps:
	@if ! dpkg-query -W -f='$${Status}\n' $(APT_PACKAGES) 2>/dev/null | grep -qv 'install ok installed' \
	    && [ "$$(dpkg-query -W -f='$${Status}\n' $(APT_PACKAGES) 2>/dev/null | wc -l)" = "3" ]; then \
	  echo "system packages present: $(APT_PACKAGES)"; \
	else \
	  echo "installing $(APT_PACKAGES)"; \
	  $$( [ "$$(id -u)" = 0 ] || echo sudo ) apt-get update -qq && \
	  $$( [ "$$(id -u)" = 0 ] || echo sudo ) apt-get install -y -qq --no-install-recommends $(APT_PACKAGES); \
	fi

# openpi-client (OpenPI's stock client, which tests/runtime run against the policy server)
# declares numpy<2, which conflicts with the pinned numpy 2 although its code works with it:
# installed on its own, without dependencies (what its client imports, msgpack, websockets and
# typing_extensions, comes with the project).  --no-cache-dir: the wheels (about 3.5 GB, most
# of them torch's CUDA libraries) are not written a second time into pip's cache, which
# saves that much disk during and after the install (a CI run once ran out of disk here).
$(STAMP): pyproject.toml | system-deps
	@[ -n "$(PYTHON)" ] || { echo "Python 3.12 not found: install it (pyenv install 3.12.1) or pass PYTHON=/path/to/python3.12"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip==26.0.1
	$(BIN)/python -m pip install -q --no-cache-dir -e '.[dev,distributed]'
	$(BIN)/python -m pip install -q --no-cache-dir --no-deps openpi-client==0.1.2
	touch $(STAMP)

# The DVC pipeline on the default preset (params.yaml); one MLflow parent run per call.
# A second call finds every stage cached and says "Data and pipelines are up to date."
repro: setup
	PATH="$(CURDIR)/$(BIN):$$PATH" PIPELINE_RUN_ID="repro-$$(date +%Y%m%d-%H%M%S)-$$$$" $(BIN)/dvc repro

# The foundation demo on its own, outside the DAG (writes outputs/demo).
demo: setup
	$(BIN)/python -m pipeline.cli.demo --out outputs/demo

# Regenerate params.yaml from configs/ (the default preset); commit it with configs/.
params: setup
	$(BIN)/python -m pipeline.config --write-params

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q -m "not slow" -n 2 --dist loadgroup --durations=25

# Everything, the slow tests too (tests/test_dvc.py: the render change through a real
# dvc repro on a copy of the smoke DAG, about 2 minutes more).
test-all: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q -n 2 --dist loadgroup

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: setup
	@for f in benchmarks/bench_*.py; do m=$$(basename $$f .py); echo "== $$m"; $(BIN)/python -m benchmarks.$$m || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
