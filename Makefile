# Two commands do everything on a fresh machine: `make simulate` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
RUNTIME := $(VENV)/.runtime-installed
DEV := $(VENV)/.dev-installed
BENCHENV := $(VENV)/.bench-installed

.PHONY: help simulate test derive check-generated review bench robustness lint clean

help:
	@echo "make simulate   set up .venv, run thesis into results/ and thesis-corrected into results/thesis-corrected/"
	@echo "make test       set up .venv with test tools, run lint, the regeneration check and all tests"
	@echo "make derive     re-derive the model with SymPy and rewrite generated/"
	@echo "make bench      benchmarks into bench/results.json and bench/BENCH.md"
	@echo "make robustness the robustness sweep into results/robustness, report docs/ROBUSTNESS.md"

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(RUNTIME): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e .
	touch $@

$(DEV): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $(RUNTIME) $@

simulate: $(RUNTIME)
	$(PY) -m flatsim simulate --scenario thesis-corrected --out results/thesis-corrected --no-animation
	$(PY) -m flatsim simulate --scenario thesis --out results --compare results/thesis-corrected
	$(PY) -m review

derive: $(DEV)
	$(PY) -m derive

check-generated: $(DEV)
	$(PY) -m derive --check

# The review stage (review/): measures with flatsim what needs a simulation, writes docs/ERRATA.md, docs/errata.json.
review: $(RUNTIME)
	$(PY) -m review

lint: $(DEV)
	$(PY) -m ruff check .

test: $(DEV)
	$(PY) -m ruff check .
	$(PY) -m mypy
	$(PY) -m pytest -q

$(BENCHENV): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test,bench]'
	touch $(RUNTIME) $(DEV) $@

bench: $(BENCHENV)
	$(PY) -m bench --out bench

ROBUSTENV := $(VENV)/.robustness-installed
$(ROBUSTENV): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[parquet]'
	touch $(RUNTIME) $@

robustness: $(ROBUSTENV)
	$(PY) -m flatsim sweep robustness --out results/robustness --workers 2 --report docs/ROBUSTNESS.md

clean:
	rm -rf $(VENV) results build *.egg-info

# Mutation testing (issue 18, tools/mutants.py): mutmut over the core modules, one shard per module, the regeneration
# check excluded; the table of docs/MUTATION.md comes from this output.
.PHONY: mutants
mutants: $(DEV)
	$(PY) -c "import mutmut" 2>/dev/null || $(PY) -m pip install -q 'mutmut==3.8.1'
	$(PY) tools/mutants.py --out /tmp/flatsim-mutants --json /tmp/flatsim-mutants/mutants.json
