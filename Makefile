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
	$(VENV)/bin/bondleg warmup
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

demo: $(STAMP)
	$(VENV)/bin/bondleg demo

# results go to results/ (untracked); `--update-committed` rewrites the committed ones
bench: $(STAMP)
	$(PY) -m benchmarks.run
	$(PY) -m benchmarks.bench_sweep
	$(PY) -m benchmarks.bench_fmu
	$(PY) -m benchmarks.bench_stiff
	$(PY) -m benchmarks.bench_compile
	$(PY) -m benchmarks.bench_executors --out results/bench_executors.json
	$(PY) -m benchmarks.bench_mujoco

lint: $(STAMP)
	$(VENV)/bin/ruff check bondleg bondgraph codegen leg_models reduction tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
