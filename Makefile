# The commands of the README: `make test`, `make book`, `make pdf`, `make report`, `make benchmark` and
# `make mutation`.
PYTHON ?= python3
# Bytecode is written, even where the environment says not to (PYTHONDONTWRITEBYTECODE): else every process of the
# tests and of the book, each chapter's kernel among them, compiles robo (and pytest the test modules) from source.
unexport PYTHONDONTWRITEBYTECODE
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# cffconvert needs jsonschema < 4, which the book's packages cannot use: it has a venv of its own, inside .venv.
CFF := $(VENV)/cffconvert
CFF_STAMP := $(CFF)/.installed

.PHONY: test book pdf report browser-test benchmark mutation zenodo clean

$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	@touch $@

$(CFF_STAMP): requirements-cffconvert.txt
	@test -x $(CFF)/bin/python || $(PYTHON) -m venv $(CFF)
	$(CFF)/bin/python -m pip install --quiet -r requirements-cffconvert.txt
	@touch $@

# The import contract (pyproject.toml, DESIGN.md) and the linter first, the workflow (actionlint), the citation
# (cffconvert) and Zenodo's record made from it, then the tests, a worker per core (pytest-xdist), in the order
# tests/conftest.py sets: the small book is built first, once for both workers, and the tests that read it run last.
test: $(STAMP) $(CFF_STAMP)
	$(BIN)/lint-imports
	$(BIN)/ruff check .
	$(BIN)/actionlint
	$(CFF)/bin/cffconvert --validate -i CITATION.cff
	@$(CFF)/bin/cffconvert -i CITATION.cff -f zenodo | diff -u .zenodo.json - \
	  || { echo ".zenodo.json is not what cffconvert makes of CITATION.cff: run make zenodo"; exit 1; }
	$(BIN)/python -m pytest -n auto --dist loadgroup --no-loadscope-reorder

# Execute every chapter with papermill, then build _build/html (offline, warnings as errors).
book: $(STAMP)
	$(BIN)/robo reproduce

# The book that `make pdf` prints: built by `make book` when there is none.
_build/html/index.html:
	$(MAKE) book

# The whole book as one PDF, _build/pdf/robo.pdf, printed by headless Chromium from a single-page build of the
# chapters `make book` executed (none runs again), copied into the site; then its checks.
pdf: $(STAMP) _build/html/index.html
	$(BIN)/robo pdf
	ROBO_BOOK_PDF=_build/pdf/robo.pdf $(BIN)/python -m pytest tests/test_pdf.py

# The replication report, _build/pdf/report.pdf (a few pages, ReScience C's form), from the results of the chapters
# `make book` executed, printed as the PDF is and copied into the site; then its checks.
report: $(STAMP) _build/html/index.html
	$(BIN)/robo report
	ROBO_REPORT_PDF=_build/pdf/report.pdf $(BIN)/python -m pytest tests/test_report.py

# The browser test against the book `make book` built (it also runs on a small book inside `make test`).
browser-test: $(STAMP)
	ROBO_BOOK_HTML=_build/html $(BIN)/python -m pytest tests/test_browser.py

# Side-by-side timings (not part of the tests; how long they take: benchmarks/README.md); tables to benchmarks/results/.
# Their reference solver (pymdptoolbox) is pinned in requirements-benchmark.txt, which the tests never need.
benchmark: $(STAMP)
	$(BIN)/python -m pip install --quiet -r requirements-benchmark.txt
	$(BIN)/python -m benchmarks $(BENCHMARK_ARGS)

# Zenodo's record of a release, .zenodo.json, generated from CITATION.cff (RELEASING.md); `make test` checks it.
zenodo: $(CFF_STAMP)
	$(CFF)/bin/cffconvert -i CITATION.cff -f zenodo > .zenodo.json

# Mutation testing of the core (not part of the tests): mutmut, pinned in requirements-mutation.txt, mutates
# robo/formalism and the blockworld's simulator, realizations, rewards and extension rules ([tool.mutmut] in
# pyproject.toml) and runs their tests against each mutant, from scratch; the counts, the wall and CPU time and
# the survivors go to tests/mutation/results.json, the equivalent survivors are listed in tests/mutation/equivalents.md.
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet -r requirements-mutation.txt
	$(BIN)/python tests/mutation/run.py

clean:
	rm -rf $(VENV) _build .pytest_cache .hypothesis mutants
