# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PY ?= python3.11
# The robot's interpreter for the deploy-only check (pyenv keeps 3.12 off PATH on these machines).
PY312 ?= $(shell python3.12 -c '' >/dev/null 2>&1 && echo python3.12 || ls $$HOME/.pyenv/versions/3.12*/bin/python3.12 2>/dev/null | tail -1)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= demo_out
DEPLOY_VENV := .venv-deploy312
# The exact versions CI tested (pip-compile output; `make lock` refreshes them from pyproject.toml).
# Installs take them as constraints, so pyproject's ranges (kept for library users) still have to
# admit every pin: a lock that contradicts pyproject fails the install instead of drifting.
LOCK := requirements/lock-py311.txt
LOCK_DEPLOY := requirements/lock-deploy-py312.txt
LOCK_VENV := .venv-lock
PIP_TOOLS := pip-tools==7.7.0
PIP := pip==26.3.1
# pip-compile keeps every pin already in a lock that still satisfies pyproject and adds what is new;
# `make lock LOCK_ARGS=--upgrade` (or `--upgrade-package NAME`) moves pins on purpose.
LOCK_ARGS ?=
COMPILE := -q --strip-extras --allow-unsafe --no-emit-index-url --no-emit-find-links $(LOCK_ARGS)
# rclpy in tests and benchmarks: loopback discovery only (each test picks its own domain id).
ROS_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST LIGHTNING_TRAV_REQUIRE_ROS=1

.PHONY: demo test test-isa test-slow test-deploy install lint bench clean lock

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q $(PIP)

$(STAMP): pyproject.toml $(LOCK) | $(BIN)/python
	$(BIN)/python -m pip install -c $(LOCK) -e '.[train,deploy,ros,dev]'
	$(BIN)/python requirements/check_lock.py $(LOCK) lightning_trav
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	bash scripts/demo.sh $(DEMO_DIR)

test: $(STAMP)
	$(ROS_ENV) $(BIN)/python -m pytest -q

# The robot's install: Python 3.12, only the deploy extra (+ test tools); torch must be absent, and
# export/ and deploy/ install as lightning_trav_export and lightning_trav_deploy, never under their
# generic folder names (-I: not read from the checkout).
test-deploy:
	@test -n "$(PY312)" || { echo "error: python3.12 not found (set PY312=...)"; exit 2; }
	rm -rf $(DEPLOY_VENV)
	$(PY312) -m venv $(DEPLOY_VENV)
	$(DEPLOY_VENV)/bin/python -m pip install -q $(PIP)
	$(DEPLOY_VENV)/bin/python -m pip install -q -c $(LOCK_DEPLOY) '.[deploy,dev]'
	$(DEPLOY_VENV)/bin/python requirements/check_lock.py $(LOCK_DEPLOY) lightning_trav
	$(DEPLOY_VENV)/bin/python -c "import importlib.util as u, sys; bad = [m for m in ('torch', 'lightning', 'torchvision') if u.find_spec(m)]; print('torch-free install:', not bad, sys.version.split()[0]); sys.exit(bool(bad))"
	$(DEPLOY_VENV)/bin/python -I -c "import importlib.util as u, sys; bad = [m for m in ('export', 'deploy') if u.find_spec(m)]; print('generic top-level packages:', bad or 'none'); sys.exit(bool(bad))"
	$(DEPLOY_VENV)/bin/lightning-trav --help
	$(DEPLOY_VENV)/bin/python -m pytest -q -p no:cacheprovider tests/deploy

# The suite with torch (ATen, oneDNN) capped at AVX2 and numpy's AVX-512 kernels off: the numeric
# bounds must hold on CPUs without AVX-512 too (onnxruntime's kernels per ISA are measured under
# qemu by benchmarks/bench_numerics_isa.py, which cannot be capped by environment).
ISA_CAP := ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 \
	NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"
test-isa: $(STAMP)
	$(ISA_CAP) $(ROS_ENV) $(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/python -m ruff check lightning_trav export deploy tests benchmarks

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(ROS_ENV) $(BIN)/python $$f || exit 1; done

# Two locks, each resolved by the interpreter that installs it (markers and wheels differ by
# Python version): 3.11 with every extra, 3.12 with the robot's (its pins held to the 3.11 lock's,
# so both test runs see the same onnxruntime and numpy). pip-compile runs in its own venvs, uses
# pip's configured indexes (torch from the local wheels) and needs no input: safe unattended.
lock:
	@test -n "$(PY312)" || { echo "error: python3.12 not found (set PY312=...)"; exit 2; }
	mkdir -p requirements
	test -x $(LOCK_VENV)311/bin/pip-compile || { $(PY) -m venv $(LOCK_VENV)311 && \
		$(LOCK_VENV)311/bin/python -m pip install -q $(PIP_TOOLS); }
	test -x $(LOCK_VENV)312/bin/pip-compile || { $(PY312) -m venv $(LOCK_VENV)312 && \
		$(LOCK_VENV)312/bin/python -m pip install -q $(PIP_TOOLS); }
	$(LOCK_VENV)311/bin/pip-compile $(COMPILE) --extra train,deploy,ros,dev -o $(LOCK) pyproject.toml
	$(LOCK_VENV)312/bin/pip-compile $(COMPILE) --extra deploy,dev -c $(LOCK) -o $(LOCK_DEPLOY) pyproject.toml

clean:
	rm -rf $(DEMO_DIR) .pytest_cache $(DEPLOY_VENV)
