# Two commands do everything on a fresh machine: `make simulate` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
FLATSIM := $(VENV)/bin/flatsim
RUNTIME := $(VENV)/.runtime-installed
DEV := $(VENV)/.dev-installed
BENCHENV := $(VENV)/.bench-installed
# pytest workers for `make test` (CI has 2 cores); PYTEST_WORKERS=0 runs serially
PYTEST_WORKERS ?= 2
PYTEST_N := $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS))

.PHONY: help simulate test test-fast test-wheel derive check-generated review bench robustness lint clean

help:
	@echo "make simulate    set up .venv; thesis-corrected into results/thesis-corrected/, thesis into results/thesis/,"
	@echo "                 the mixed team into results/mixed/, all three side by side in results/REPORT.md,"
	@echo "                 then the review (docs/ERRATA.md)"
	@echo "make test        set up .venv with the test tools; ruff, mypy and every test (pytest $(PYTEST_N))"
	@echo "make test-fast   the same without the tests marked slow"
	@echo "make test-wheel  build the wheel, install it in a fresh venv outside the checkout, run it there"
	@echo "make derive      re-derive the model with SymPy and rewrite generated/"
	@echo "make review      simulate what the errata need; write docs/ERRATA.md and docs/errata.json"
	@echo "make bench       benchmarks into bench/results.json and bench/BENCH.md"
	@echo "make robustness  the robustness sweep into results/robustness, report docs/ROBUSTNESS.md"
	@echo "make clean       remove .venv, results/, build/ and dist/"

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(RUNTIME): pyproject.toml setup.py | $(PY)
	$(PY) -m pip install -q -e .
	touch $@

$(DEV): pyproject.toml setup.py | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $(RUNTIME) $@

# Each scenario into its own folder (result folders are replaced atomically, so never --out results).
simulate: $(RUNTIME)
	$(FLATSIM) simulate --scenario thesis-corrected --out results/thesis-corrected --no-animation
	$(FLATSIM) simulate --scenario thesis --out results/thesis --compare results/thesis-corrected
	$(FLATSIM) simulate --scenario mixed --out results/mixed --no-animation  # issue 16: a mixed team (car, trailer)
	$(FLATSIM) compare results/thesis results/thesis-corrected results/mixed --out results/REPORT.md
	$(PY) -m review

derive: $(DEV)
	$(PY) -m derive

check-generated: $(DEV)
	$(PY) -m derive --check

# The review stage (review/): measures with flatsim what needs a simulation, writes docs/ERRATA.md, docs/errata.json.
review: $(RUNTIME)
	$(PY) -m review
	$(PY) -m review.string_stability

lint: $(DEV)
	$(PY) -m ruff check .

test: $(DEV)
	$(PY) -m ruff check .
	$(PY) -m mypy
	$(PY) -m pytest -q $(PYTEST_N)

test-fast: $(DEV)
	$(PY) -m ruff check .
	$(PY) -m mypy
	$(PY) -m pytest -q $(PYTEST_N) -m 'not slow'

test-wheel: $(DEV)
	$(PY) -m pytest -q tests/test_wheel.py

$(BENCHENV): pyproject.toml setup.py | $(PY)
	$(PY) -m pip install -q -e '.[test,bench]'
	touch $(RUNTIME) $(DEV) $@

bench: $(BENCHENV)
	$(PY) -m bench --out bench

ROBUSTENV := $(VENV)/.robustness-installed
$(ROBUSTENV): pyproject.toml setup.py | $(PY)
	$(PY) -m pip install -q -e '.[parquet]'
	touch $(RUNTIME) $@

robustness: $(ROBUSTENV)
	$(FLATSIM) sweep robustness --out results/robustness --workers 2 --report docs/ROBUSTNESS.md

clean:
	rm -rf $(VENV) results build dist *.egg-info

# Mutation testing (issue 18, tools/mutants.py): mutmut over the core modules, one shard per module, the regeneration
# check excluded; the table of docs/MUTATION.md comes from this output.
MUTANTSENV := $(VENV)/.mutants-installed
$(MUTANTSENV): pyproject.toml setup.py $(DEV)
	$(PY) -m pip install -q -e '.[test,mutants]'
	touch $@

.PHONY: mutants
mutants: $(MUTANTSENV)
	$(PY) tools/mutants.py --out /tmp/flatsim-mutants --json /tmp/flatsim-mutants/mutants.json
