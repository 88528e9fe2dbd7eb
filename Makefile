# rptcal — set-up is two commands: `make demo` and `make test`.
# Each creates or refreshes .venv (only Python >= 3.11 is needed on the machine).

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# after installing, compile the kernels once (and their ahead-of-time module): not in the first run
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/rptcal warmup
	@touch $(STAMP)

venv: $(STAMP)

# the tests run in one process per core (pytest-xdist; each test file stays in one process, so its
# module fixtures are built once); TEST_JOBS=0 runs them all in the pytest process
TEST_JOBS ?= $(shell $(PYTHON) -c "import os; print(2 if len(os.sched_getaffinity(0)) >= 2 else 0)" 2>/dev/null || echo 0)

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MPLBACKEND=Agg $(BIN)/python -m pytest -q -p no:cacheprovider -n $(TEST_JOBS) --dist loadfile tests

lint: $(STAMP)
	$(BIN)/ruff check rptcal tests benchmarks

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/rptcal pipeline datasets/project.toml
	@echo "demo: open reports/synthetic-cr-rpt/index.html (bundle in bundles/)"

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf build .pytest_cache
