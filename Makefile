# Two set-up commands for a fresh machine: `make demo` and `make test` (each creates .venv if missing).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow bench browser clean-venv

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch pinned first: the CPU wheel on disk; an unpinned torch would pull a multi-GB CUDA build
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[dev,ray,bench,peers,view]"
	# the CPU kernels compiled now, into numba's on-disk cache, not at the first query of a test or the demo
	$(VENV)/bin/cssdf warmup
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cssdf demo --out out/demo

# headless Chromium for the viewer's browser tests (Debian's chromium, where this user may apt-get; else they skip)
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || \
	    { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1; }; } && \
	  echo "installed chromium (apt-get) for the browser tests"; } || \
	  echo "no chromium and no apt-get as root: the viewer's browser tests skip"

test: $(STAMP) browser
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests
	$(PY) -m pytest -q tests

test-slow: $(STAMP)  # the full sweeps that make test samples (marker "slow")
	$(PY) -m pytest -q tests -m slow

bench: $(STAMP)
	$(PY) -m cssdf.bench

clean-venv:
	rm -rf $(VENV)
