# bondleg: `make demo` and `make test` work on a fresh machine with only Python 3.11.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv test test-slow demo bench lint clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow || [ $$? -eq 5 ]  # exit 5: no test is marked slow yet

demo: $(STAMP)
	$(VENV)/bin/bondleg demo

bench: $(STAMP)  # writes under results/ only (never a tracked file)
	$(PY) -m benchmarks.run --out results/bench_results.json
	$(PY) -m benchmarks.bench_sweep --out results/sweep_results.json
	$(PY) -m benchmarks.bench_executors --out results/bench_executors.json

lint: $(STAMP)
	$(VENV)/bin/ruff check bondleg bondgraph codegen leg_models reduction tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
