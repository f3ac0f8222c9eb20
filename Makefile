# bondleg: `make demo` and `make test` work on a fresh machine with only Python 3.11.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
WARM   := $(VENV)/.warm

.PHONY: venv test test-slow demo bench lint clean

venv: $(WARM)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	@echo "make: installing bondleg and its dev extras into $(VENV) (pip shows its progress)"
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -e '.[dev]'
	touch $(STAMP)

# the integrators and built-in kernels, compiled once into the user's kernel cache; the tests
# use a fresh private cache of their own each session, so `make test` does not need this
$(WARM): $(STAMP)
	$(VENV)/bin/bondleg warmup
	touch $(WARM)

# one line per test file with its time as it finishes (tests/conftest.py), the 20 slowest at the end
test: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider --durations=20 -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider --durations=20 -m slow

demo: $(WARM)
	$(VENV)/bin/bondleg demo

# results go to results/ (untracked); `--update-committed` rewrites the committed ones
bench: $(WARM)
	$(PY) -m benchmarks.run
	$(PY) -m benchmarks.bench_sweep
	$(PY) -m benchmarks.bench_fmu
	$(PY) -m benchmarks.bench_stiff
	$(PY) -m benchmarks.bench_compile
	$(PY) -m benchmarks.bench_executors --out results/bench_executors.json
	$(PY) -m pip install --quiet -e '.[bench]' || echo "MuJoCo not installed: bench_mujoco will skip"
	$(PY) -m benchmarks.bench_mujoco

lint: $(STAMP)
	$(VENV)/bin/ruff check bondleg bondgraph codegen mechanisms leg_models reduction gaits sweep tests benchmarks

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
