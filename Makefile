# The two commands of the README: `make quickstart` (the main job) and `make test`.
# Both run `make setup` first (idempotent: a second run on the same machine takes
# seconds; the first builds mmcv 2.1.0 with its ops, ~13 min on 2 cores, cached in
# $(MONO3D_WHEEL_CACHE)).
VENV ?= .venv
PY := $(VENV)/bin/python
export MONO3D_WHEEL_CACHE ?= $(HOME)/.cache/mono3d_plugins/wheels

.PHONY: setup quickstart test test-fast lint clean

setup:
	@bash tools/setup_env.sh

# QUICKSTART_ARGS: more mono3d-quickstart options, e.g. --copy-report-to docs/quickstart
quickstart: setup
	$(PY) -m mono3d_plugins.cli.quickstart --work-dir work_dirs/quickstart $(QUICKSTART_ARGS)

test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -ra --durations=15 tests

test-fast: setup
	$(PY) -m pytest -ra -m "not slow" tests

lint: setup
	$(VENV)/bin/ruff check .

clean:
	rm -rf work_dirs .pytest_cache .ruff_cache
