# The two set-up commands of the README. Each creates .venv if it is missing.
#   make demo   runs the main job (the demo graph: talker -> listener, recorded and replayed)
#   make test   runs the whole default test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT := out

.PHONY: demo test lint bench

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/birdie launch launch/files/demo.toml --record $(OUT)/demo.mcap --duration 5
	$(VENV)/bin/birdie info $(OUT)/demo.mcap
	$(VENV)/bin/birdie launch launch/files/demo_replay.toml --duration 6

test: $(VENV)/.installed
	$(PY) -m pytest -q -m "not slow"

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(VENV)/.installed
	$(VENV)/bin/birdie bench
