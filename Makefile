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

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MPLBACKEND=Agg $(BIN)/python -m pytest -q -p no:cacheprovider tests

lint: $(STAMP)
	$(BIN)/ruff check rptcal tests benchmarks

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/rptcal pipeline datasets/project.toml
	@echo "demo: open reports/synthetic-cr-rpt/index.html (bundle in bundles/)"

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf build .pytest_cache
