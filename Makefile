# Every target bootstraps what it needs from this repository's own files:
# system packages (scripts/bootstrap-system.sh, apt-get, only when missing)
# and a .venv built from pyproject.toml.
# Prefer the distribution's CPython (Debian builds it with PGO and LTO: the per-event
# quaternion path runs ~35 % faster than on a plain source build); any python3 >= 3.11
# with venv and ensurepip will do.
PYTHON ?= $(shell for p in /usr/bin/python3 python3; do \
	$$p -c 'import sys, venv, ensurepip; sys.exit(sys.version_info < (3, 11))' 2>/dev/null \
	&& { echo $$p; break; }; done)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test test-kernel bench lint soak system clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): pyproject.toml setup.py src/trackballd/controller/_native.c src/trackballd/stream/_wire.c src/trackballd/_cext.h | $(VENV)/bin/python
	$(PY) -m pip install -q -e '.[test,lint,bench]'
	touch $(STAMP)

system:
	@bash scripts/bootstrap-system.sh

# Bytecode first: an environment with PYTHONDONTWRITEBYTECODE=1 (this project's CI VM)
# would otherwise compile every imported module again in each of the tests' subprocesses.
run: system $(STAMP)
	@$(PY) -m compileall -q src >/dev/null
	$(VENV)/bin/trackballd demo

test: system $(STAMP)
	@$(PY) -m compileall -q src tests >/dev/null
	$(PY) -m pytest -q -p no:cacheprovider

# The kernel tier: the distribution's kernel in QEMU (TCG), uhid virtual devices, the
# tests in tests/kernel run inside it (docs/architecture.md, "Test tiers").
# Exit 77 from the runner means it cannot run here (no QEMU or kernel image).
# Python in the guest is ~10x slower and cannot keep what it compiles (a tmpfs overlay
# on a read-only host root), so the host compiles first: bytecode for every module, and
# pytest's assert-rewritten test modules (a collection with bytecode writing on). Only
# the plugin the tier uses is loaded (pytest-timeout): the entry-point scan over every
# installed package, and hypothesis' plugin (its imports, rewritten by pytest, and its
# end-of-run summary), are seconds of a slow guest for nothing.
KERNEL_PYTEST = $(PY) -m pytest -q -p no:cacheprovider --disable-plugin-autoload -p pytest_timeout --color=no
test-kernel: system $(STAMP)
	@$(PY) -m compileall -q src tests >/dev/null
	@env -u PYTHONDONTWRITEBYTECODE $(KERNEL_PYTEST) --collect-only tests/kernel >/dev/null
	@python3 scripts/kernel_vm.py --timeout 420 -- $(KERNEL_PYTEST) \
		--durations=12 tests/kernel; rc=$$?; \
	if [ $$rc = 77 ]; then echo "test-kernel: SKIPPED (see the reason above)"; exit 0; fi; exit $$rc

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests bench
	$(VENV)/bin/ruff format --check src tests bench
	$(VENV)/bin/mypy

bench: system $(STAMP)
	$(PY) -m bench

soak: system $(STAMP)
	TRACKBALLD_SOAK=1 $(PY) -m pytest -q -p no:cacheprovider tests/reliability -m soak

clean:
	rm -rf $(VENV) build src/*.egg-info
