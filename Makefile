# The two set-up commands of the README. Each creates .venv if it is missing.
#   make rally  runs the main job: a 10-serve lockstep sim rally, out/rally/rally.{json,mcap}
#   make test   runs the whole default test suite
# Also: make demo (the talker/listener graph, recorded and replayed), make bench, make lint.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT := out

.PHONY: rally demo test lint bench

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

rally: $(VENV)/.installed
	$(VENV)/bin/birdie rally --serves 10 --lockstep --out $(OUT)/rally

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
