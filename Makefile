SHELL := /bin/bash
PYTHON ?= python
# torch is pinned to the version whose CPU wheel lies on the development machines' disk (pip's find-links); an
# unpinned torch would pull a CUDA build of several GB. Elsewhere install the CPU build first (install.md).
TORCH ?= torch==2.13.0
PYTEST_ARGS ?=

.PHONY: install demo test pytest pytest-fast doc type lint format check-codestyle commit-checks clean

install:
	$(PYTHON) -m pip install --quiet --disable-pip-version-check "$(TORCH)" -e ".[all]"

# The main job: a short OffPolicyPPO run on Hopper-v4 with a progress bar; saves model and plot.
demo: install
	OMP_NUM_THREADS=1 $(PYTHON) -m sb3_offppo.quickstart --env Hopper-v4 --timesteps 50000 --out quickstart

# The whole test suite, learning checks included (what CI runs).
test: install pytest

pytest:
	OMP_NUM_THREADS=1 $(PYTHON) -m pytest -n 2 --durations=15 $(PYTEST_ARGS)

# Without the learning checks and end-to-end runs marked slow.
pytest-fast:
	OMP_NUM_THREADS=1 $(PYTHON) -m pytest -n 2 -m "not slow" $(PYTEST_ARGS)

# The documentation site (docs/) into docs/_build/html; any warning is an error.
doc:
	$(PYTHON) -m sphinx -W --keep-going -b html docs docs/_build/html

type:
	mypy

lint:
	ruff check .

format:
	ruff check --select I --fix .
	ruff format .

check-codestyle:
	ruff format --check .

commit-checks: format type lint

clean:
	rm -rf build dist *.egg-info .pytest_cache .mypy_cache .ruff_cache quickstart docs/_build
