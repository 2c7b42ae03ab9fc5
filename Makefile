# Two entry points: `make demo` (main job) and `make test`. Both create .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml setup.py constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	PIP_CONSTRAINT=constraints.txt $(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# the install compiles the kernels and default FMUs into common/_prebuilt (setup.py); after an edit of
# their sources --if-stale compiles them again (a no-op otherwise)
demo: $(STAMP)
	$(BIN)/python -m pneumo_cli.prebuild --if-stale
	$(BIN)/pneumo demo --out results

test: $(STAMP)
	$(BIN)/python -m pneumo_cli.prebuild --if-stale
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -n auto --dist loadfile

# the goals table last; BENCH_GOALS=--slow also times make demo and make test (minutes)
bench: $(STAMP)
	for f in bench/bench_*.py; do [ $$f = bench/bench_goals.py ] || $(BIN)/python $$f || exit 1; done
	$(BIN)/python bench/bench_goals.py $(BENCH_GOALS)

clean:
	rm -rf $(VENV) results build .pytest_cache .mypy_cache common/_prebuilt
