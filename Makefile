# The README's commands. `make run` and `make test` each set everything up first.
#
#   make setup   system packages when missing (headless GL, Graphviz), then create .venv/ (or
#                reuse it) and install the project into it
#   make run     setup, then run the main job: executive run cell_configs/shelf_035.yaml
#   make test    setup, then the default test suite (unit + sim; `slow` tests excluded)
#   make lint    ruff check, ruff format --check and the import contracts (pyproject.toml: tool.importlinter)

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-complete
export MUJOCO_GL ?= egl

.PHONY: setup run test lint system-deps clean-venv

# Headless GL for MuJoCo (EGL through Mesa), and Graphviz's `dot` for `executive tree
# --format png`. Installed when missing and we are root with apt; otherwise one line names
# the packages (headless GL is required; Graphviz only for PNG trees, so setup goes on).
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing libegl1 libgl1-mesa-dri for headless rendering"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1-mesa-dri; \
	  else \
	    echo "missing headless GL: install libegl1 libgl1-mesa-dri (or libosmesa6 and set MUJOCO_GL=osmesa)"; exit 1; \
	  fi; \
	fi
	@if ! command -v dot >/dev/null; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing graphviz for executive tree --format png"; \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz || \
	      { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq graphviz; } || \
	      echo "could not install graphviz: executive tree --format png needs it (the other formats work without it)"; \
	  else \
	    echo "no Graphviz 'dot': install graphviz for executive tree --format png (the other formats work without it)"; \
	  fi; \
	fi

$(STAMP): pyproject.toml Makefile
	@$(MAKE) --no-print-directory system-deps
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# NOTE: torch first and pinned: 2.13.0 is the CPU build on this disk; an unpinned torch
	# pulls a multi-GB CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	# NOTE: robosuite without its declared deps: it asks for the GUI opencv-python, which would
	# clash with opencv-python-headless; pyproject.toml lists its real needs instead.
	$(BIN)/python -m pip install -q --no-deps robosuite==1.5.2
	$(BIN)/python -m pip install -q -e '.[dev,rl]'
	$(BIN)/python -m executive.environment_check
	touch $(STAMP)

setup: $(STAMP)

run: setup
	$(BIN)/executive run cell_configs/shelf_035.yaml

test: setup
	$(BIN)/python -m pytest -q --durations=20

LINTED := executive skills models perception tests benchmarks

lint: setup
	$(BIN)/ruff check $(LINTED)
	$(BIN)/ruff format --check $(LINTED)
	$(BIN)/lint-imports

clean-venv:
	rm -rf $(VENV)
