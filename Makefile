# The commands of the README: `make test`, `make book` and `make benchmark`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test book browser-test benchmark clean

$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	@touch $@

# The import contract (pyproject.toml, DESIGN.md) and the linter first, then the tests, a worker per core
# (pytest-xdist); the tests of the small book share one worker, so that it is built once.
test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n auto --dist loadgroup

# Execute every chapter with papermill, then build _build/html (offline, warnings as errors).
book: $(STAMP)
	$(BIN)/robo reproduce

# The browser test against the book `make book` built (it also runs on a small book inside `make test`).
browser-test: $(STAMP)
	ROBO_BOOK_HTML=_build/html $(BIN)/python -m pytest tests/test_browser.py

# Side-by-side timings (not part of the tests): 11 to 15 minutes on 2 cores; tables to benchmarks/results/.
# Their reference solver (pymdptoolbox) is pinned in requirements-benchmark.txt, which the tests never need.
benchmark: $(STAMP)
	$(BIN)/python -m pip install --quiet -r requirements-benchmark.txt
	$(BIN)/python -m benchmarks $(BENCHMARK_ARGS)

clean:
	rm -rf $(VENV) _build .pytest_cache .hypothesis
