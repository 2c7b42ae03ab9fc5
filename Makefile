# Two entry points: `make demo` (main job) and `make test`. Both create .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pneumo demo --out results

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n auto --dist loadfile

# the goals table last; BENCH_GOALS=--slow also times make demo and make test (minutes)
bench: $(STAMP)
	for f in bench/bench_*.py; do [ $$f = bench/bench_goals.py ] || $(BIN)/python $$f || exit 1; done
	$(BIN)/python bench/bench_goals.py $(BENCH_GOALS)

clean:
	rm -rf $(VENV) results build .pytest_cache
