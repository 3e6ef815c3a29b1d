# Two commands do all set-up: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint format bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m fdident.demo --out out

# The test modules are spread over the cores (pytest-xdist); a module's tests and its
# module-scoped fixtures (the shared blind fit, the FMU builds) stay on one worker.
PYTEST_CORES ?= auto

test: $(STAMP)
	$(BIN)/ruff check fdident tests benchmarks
	$(BIN)/ruff format --check fdident tests benchmarks
	$(BIN)/python -m pytest -n $(PYTEST_CORES) --dist loadscope

test-fast: $(STAMP)
	$(BIN)/python -m pytest -n $(PYTEST_CORES) --dist loadscope -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check fdident tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format fdident tests benchmarks
	$(BIN)/ruff check --fix fdident tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py

clean:
	rm -rf out .pytest_cache .ruff_cache
