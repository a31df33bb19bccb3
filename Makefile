# wamrt: the two commands of the README's quick start.
#   make run   - set up .venv (the package and mypyc) and start the whole system
#   make test  - set up .venv (+ test and train extras, + system packages when root) and run every check
#                and test
#   make check - the fast lane: lint, types and unit tests (no processes, browser, VM or long runs)
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
RUN_STAMP := $(VENV)/.installed-run
STAMP := $(VENV)/.installed
SYSSTAMP := $(VENV)/.sysdeps
PYTEST_ARGS ?=
# Debian packages the tests use: Chromium for browser tests, rt-tests for cyclictest, systemd for
# systemd-analyze, QEMU + a Debian kernel + busybox for the real-SocketCAN VM tests, can-utils (candump,
# canplayer, log2long) to read and replay bus traces.
SYSTEM_PACKAGES := chromium rt-tests systemd qemu-system-x86 linux-image-amd64 busybox-static kmod can-utils

.PHONY: run test check venv native sysdeps lint typecheck pytest unit experiment clean

# What make run needs: the package (no torch: the daemon evaluates the network in plain floats) and mypyc.
$(RUN_STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[native]'
	touch $(RUN_STAMP)

# What make test needs besides: the test tools and torch (wamrt train and its tests).
$(STAMP): $(RUN_STAMP)
	$(PY) -m pip install -q -e '.[test,train]'
	touch $(STAMP)

venv: $(STAMP)

# The control loop's modules compiled with mypyc, in place (a no-op when current; interpreted without a
# C compiler). See wamrt/native.py.
native: $(RUN_STAMP)
	$(PY) -m wamrt.native_build

# System packages, installed only when running as root and only if something is missing (it says which
# before installing them).
$(SYSSTAMP):
	@if [ "$$(id -u)" = "0" ] && command -v apt-get >/dev/null; then \
	  missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	  if [ -n "$$missing" ]; then \
	    echo "make test runs as root: installing Debian packages for its tests:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	  fi; \
	else echo "not root or no apt-get: system packages not installed (tests that need them will skip)"; fi
	@mkdir -p $(VENV) && touch $(SYSSTAMP)

sysdeps: $(SYSSTAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check wamrt sim_backend dashboard tests
	$(VENV)/bin/ruff format --check wamrt sim_backend dashboard tests

typecheck: $(STAMP)
	$(VENV)/bin/mypy wamrt sim_backend dashboard

pytest: $(STAMP) $(SYSSTAMP) native
	WAMRT_REQUIRE_NATIVE=1 $(PY) -m pytest -q $(PYTEST_ARGS)

test: lint typecheck pytest

# The inner loop (under 90 s): lint, types and the unit tests, without the tests that start processes,
# real-time loops, a browser or the VM, and without the few long computations (tests/conftest.py).
check: lint typecheck unit

unit: $(STAMP)
	$(PY) -m pytest -q -m "not process and not browser and not vcan and not slow" $(PYTEST_ARGS)

run: $(RUN_STAMP) native
	$(VENV)/bin/wamrt demo

experiment: $(RUN_STAMP) native
	$(VENV)/bin/wamrt experiment --compare --out out/experiment

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
	find wamrt -name '*.so' -delete
