# Developer commands of balance_ros. Everything runs from the project venv in .venv/.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
BOOTSTRAP_PYTHON := $(shell command -v python3.11 || command -v python3)
DEMO_ARGS ?=
PYTEST_ARGS ?=

.PHONY: venv demo test clean

venv: $(STAMP)

# Create the venv only when it is missing; it must be Python 3.11.
$(PY):
	@$(BOOTSTRAP_PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "Python 3.11 is required, found " + sys.version.split()[0])'
	$(BOOTSTRAP_PYTHON) -m venv $(VENV)

# Re-install whenever the pinned requirements or the package metadata change.
# --use-pep517 makes the editable install put console scripts in .venv/bin: the legacy
# `setup.py develop` route would follow setup.cfg's [develop] script_dir meant for colcon.
$(STAMP): requirements.txt setup.py setup.cfg | $(PY)
	$(PY) -m pip install -r requirements.txt
	$(PY) -m pip install --use-pep517 -e .
	touch $@

demo: venv
	$(PY) -m balance_ros.tools.demo $(DEMO_ARGS)

test: venv
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest -q -p no:cacheprovider --durations=20 test $(PYTEST_ARGS)

clean:
	rm -rf build install log out *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
