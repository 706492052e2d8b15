# dac-ros workspace commands. `make help` lists them.
SHELL := /bin/bash
PYTHON ?= python3
PYTEST_ARGS ?=
DEMO_ARGS ?=

.PHONY: help setup test demo lock clean

help:
	@echo "make setup   create .venv, install the pinned packages, patch the ROS wheels, colcon build (idempotent)"
	@echo "make test    set up, then run the test suite (pytest test); PYTEST_ARGS='-k name' narrows it"
	@echo "make demo    set up, record demonstrations, train DAC over ROS, report; DEMO_ARGS='--demos 5 --steps 1500'"
	@echo "make lock    re-resolve requirements/base.txt in a scratch venv into requirements/constraints.txt"
	@echo "make clean   remove build/, install/ and log/ (keeps .venv)"

setup:
	@$(PYTHON) tools/setup_workspace.py

test: setup
	@source tools/env.sh && python -m pytest test $(PYTEST_ARGS)

demo: setup
	@source tools/env.sh && python tools/demo.py $(DEMO_ARGS)

lock:
	@set -euo pipefail; tmp=$$(mktemp -d); \
	$(PYTHON) -m venv "$$tmp/venv"; \
	"$$tmp/venv/bin/pip" install --quiet --disable-pip-version-check -r requirements/base.txt; \
	{ echo "# The full resolved set of base.txt, produced by \`pip freeze --all\` in a fresh"; \
	  echo "# venv. Regenerate it with \`make lock\` after changing base.txt or ros.txt."; \
	  "$$tmp/venv/bin/pip" freeze --all | grep -vE '^(pip|wheel)=='; } > requirements/constraints.txt; \
	rm -rf "$$tmp"; echo "requirements/constraints.txt updated"

clean:
	rm -rf build install log
