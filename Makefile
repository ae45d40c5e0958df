# Two set-up commands for a fresh machine: `make demo` and `make test` (each creates .venv if missing).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow bench clean-venv

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# torch pinned first: the CPU wheel on disk; an unpinned torch would pull a multi-GB CUDA build
	$(PY) -m pip install --quiet "torch==2.13.0"
	$(PY) -m pip install --quiet -e ".[dev,ray,bench]"
	# the CPU kernels compiled now, into numba's on-disk cache, not at the first query of a test or the demo
	$(VENV)/bin/cssdf warmup
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cssdf demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests
	$(PY) -m pytest -q tests

test-slow: $(STAMP)  # the full sweeps that make test samples (marker "slow")
	$(PY) -m pytest -q tests -m slow

bench: $(STAMP)
	$(PY) -m cssdf.bench

clean-venv:
	rm -rf $(VENV)
