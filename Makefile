# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PY ?= python3.11
# The robot's interpreter for the deploy-only check (pyenv keeps 3.12 off PATH on these machines).
PY312 ?= $(shell python3.12 -c '' >/dev/null 2>&1 && echo python3.12 || ls $$HOME/.pyenv/versions/3.12*/bin/python3.12 2>/dev/null | tail -1)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= demo_out
DEPLOY_VENV := .venv-deploy312
# rclpy in tests and benchmarks: loopback discovery only (each test picks its own domain id).
ROS_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST LIGHTNING_TRAV_REQUIRE_ROS=1

.PHONY: demo test test-slow test-deploy install lint bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -e '.[train,deploy,ros,dev]'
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
	$(DEPLOY_VENV)/bin/python -m pip install -q --upgrade pip
	$(DEPLOY_VENV)/bin/python -m pip install -q '.[deploy,dev]'
	$(DEPLOY_VENV)/bin/python -c "import importlib.util as u, sys; bad = [m for m in ('torch', 'lightning', 'torchvision') if u.find_spec(m)]; print('torch-free install:', not bad, sys.version.split()[0]); sys.exit(bool(bad))"
	$(DEPLOY_VENV)/bin/python -I -c "import importlib.util as u, sys; bad = [m for m in ('export', 'deploy') if u.find_spec(m)]; print('generic top-level packages:', bad or 'none'); sys.exit(bool(bad))"
	$(DEPLOY_VENV)/bin/lightning-trav --help
	$(DEPLOY_VENV)/bin/python -m pytest -q -p no:cacheprovider tests/deploy

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/python -m ruff check lightning_trav export deploy tests benchmarks

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(ROS_ENV) $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(DEMO_DIR) .pytest_cache $(DEPLOY_VENV)
