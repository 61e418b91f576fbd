# The two commands a new user needs: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: install run test bench lint format clean chromium js

install: $(STAMP)

$(STAMP): pyproject.toml package.json package-lock.json js/three-entry.js
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[dev]'
	$(MAKE) js
	touch $(STAMP)

# The report's 3-D replay draws with three.js (npm, MIT): `npm ci` installs the locked
# versions, esbuild bundles them into one script the report inlines (no network at
# run time), and three.js's LICENSE is copied beside it (the page embeds it too).
VENDOR := src/servocell/report/vendor
js:
	npm ci --ignore-scripts --no-audit --no-fund
	mkdir -p $(VENDOR)
	node_modules/.bin/esbuild js/three-entry.js --bundle --format=iife --global-name=THREE \
	  --minify --legal-comments=none --log-level=warning --outfile=$(VENDOR)/three.bundle.js
	cp node_modules/three/LICENSE $(VENDOR)/three.LICENSE

run: $(STAMP)
	MPLBACKEND=Agg $(BIN)/servocell reproduce --out out

test: $(STAMP) chromium
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --durations=15

# The report's browser test drives Debian's chromium (CI runs as root). If it cannot
# be installed here, say so and go on: that one test then fails and says why.
chromium:
	@command -v chromium >/dev/null || (apt-get update && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium) || \
	  echo "warning: could not install chromium; tests/test_report.py will fail" >&2

bench: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python benchmarks/run.py --out out/bench.json

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

clean:
	rm -rf out .pytest_cache
