# lvdyn: build, test, benchmark and report.  Every target builds its own .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test report bench lint clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check launcher_cli tests benchmarks scripts
	$(BIN)/mypy launcher_cli/physics

test: lint
	$(BIN)/pytest -q

report: $(STAMP)
	PATH=$(abspath $(BIN)):$$PATH bash scripts/run_all.sh results
	$(BIN)/python scripts/make_report.py results

bench: $(STAMP)
	@set -e; for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b; done

clean:
	rm -rf $(VENV) results/*/ results/bench
