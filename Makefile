# muscle_cli: every target builds its own virtual environment from pyproject.toml.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup warmup kernels lint test test-all demo demo-real bench golden sample clean

setup: $(STAMP)

# Re-installs only when pyproject.toml changed (the stamp is older than it).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/muscle warmup
	touch $(STAMP)

# Compile the recorded numba kernels into numba's cache (setup does it once after installing).
warmup: setup
	$(BIN)/muscle warmup

# Re-record which numba kernels the commands call, with which argument types (the list `muscle
# warmup` compiles, muscle_cli/kernel_signatures.py): every process of the fast suite adds its own.
kernels: setup
	rm -rf build/kernels
	MUSCLE_RECORD_KERNELS=$(CURDIR)/build/kernels $(BIN)/python -m pytest -q $(XDIST)
	$(BIN)/python -c "import pathlib, muscle_cli.warmup as w; \
	  print(w.merge(sorted(pathlib.Path('build/kernels').glob('part-*.py')), w.SIGNATURES_FILE), 'signatures')"

# ruff with pyproject's [tool.ruff] rules (CI runs it before the tests).
lint: setup
	$(BIN)/ruff check .

# The fast suite (slow tests excluded by pyproject's addopts), in TEST_JOBS processes (pytest-xdist;
# --dist loadfile keeps each test file, and so its module-scoped fixtures, in one process).
# TEST_JOBS=0 runs it in this one process.
TEST_JOBS ?= 2
XDIST     := $(if $(filter 0,$(TEST_JOBS)),,-n $(TEST_JOBS) --dist loadfile)
test: setup
	$(BIN)/python -m pytest -q $(XDIST)

# Everything, slow tests included.
test-all: setup
	$(BIN)/python -m pytest -q -m '' $(XDIST)

# The sample arm workflow (pipelines/arm.yaml) into build/arm/; a second run skips every step.
demo: setup
	$(BIN)/muscle run pipelines/arm.yaml
	@echo "Previews: build/arm/*.png (one per stage) and build/arm/simulate.png (the contraction);"
	@echo "report page: build/arm/index.html (opens from disk in any browser)"

# The same workflow on real scan-derived anatomy (pipelines/arm_bodyparts3d.yaml, the BodyParts3D
# arm in sample_data/bodyparts3d/) into build/arm_bodyparts3d/.
demo-real: setup
	$(BIN)/muscle run pipelines/arm_bodyparts3d.yaml
	@echo "Previews: build/arm_bodyparts3d/*.png; report page: build/arm_bodyparts3d/index.html"

bench: setup
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/python benchmarks/run.py

# Regenerates golden outputs for review (never run by tests).
golden: setup
	$(BIN)/python tests/golden/make_golden.py

# Regenerates the committed sample data (deterministic).
sample: setup
	$(BIN)/python sample_data/make_arm.py sample_data

clean:
	rm -rf build .pytest_cache
