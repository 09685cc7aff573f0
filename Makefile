# Quick start: `make demo` (CMJ on the shipped model) and `make test`. Each creates .venv itself.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/musclesim: pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY) on PATH (or: make PY=python3 ...)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	@# the OpenSim oracle tests need the opensim extra; where it cannot be installed they skip
	$(BIN)/pip install --quiet -e '.[opensim]' || echo "opensim could not be installed: the OpenSim tests will skip"
	@touch $@

.PHONY: venv demo test test-slow test-all lint bench clean
venv: $(BIN)/musclesim

# the quick single-shooting jump, then the real optimum by collocation (from standing still)
# confirmed by multiple shooting; results/cmj_best ships the best audited one. One OpenMP/BLAS
# thread for the second, as the README's numbers were measured (39.34 and 39.51 cm): a run
# without it (in a clean clone, the only difference we know of) gave 39.24 and 39.43 cm
demo: venv
	$(BIN)/python examples/cmj.py --out results/cmj
	OMP_NUM_THREADS=1 $(BIN)/python examples/cmj_collocation.py --out results/cmj_best \
		--single-shooting results/cmj

# the default suite (tests marked slow deselected: pyproject.toml) on every core (pytest-xdist;
# a module's tests stay on one worker, so its fixtures are built once); test-slow: only the slow
# ones; test-all: both (.ci/run runs test, then test-slow)
test: venv
	$(BIN)/python -m pytest -q -n auto --dist loadfile

test-slow: venv
	$(BIN)/python -m pytest -q -m slow

test-all: venv
	$(BIN)/python -m pytest -q -m "slow or not slow"

lint: venv
	$(BIN)/ruff check .

bench: venv
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) results .pytest_cache
