# The two commands of the README: `make demo` and `make test`. Each creates .venv on first use,
# installing the exact versions of requirements.lock.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
OUT ?= demo-output

.PHONY: demo test lint bench browser lock clean fuzz

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check -c requirements.lock -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/asreplay demo --out $(OUT)

# Headless chromium for the report tests (Debian package; installed once, needs root).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the browser tests"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "warning: could not install chromium; browser tests will fail"; }

test: $(STAMP) browser
	$(BIN)/python -m pytest -n 2 -q

# The fuzz suite for longer than `make test` gives it (tests/fuzz; FUZZ_EXAMPLES per property).
FUZZ_EXAMPLES ?= 3000
fuzz: $(STAMP)
	ASREPLAY_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest -n 2 -q tests/fuzz

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy replay schemes importers reports

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# Refresh the lock after changing pyproject.toml dependencies.
lock:
	rm -rf .lock-venv && $(PYTHON) -m venv .lock-venv
	.lock-venv/bin/pip install --quiet -e '.[dev]'
	.lock-venv/bin/pip freeze --exclude-editable | grep -v '^-e' > requirements.lock
	rm -rf .lock-venv

clean:
	rm -rf $(OUT) .pytest_cache .mypy_cache .ruff_cache
