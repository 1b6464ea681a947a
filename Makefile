# Two set-up commands (each creates the virtual environment when missing):
#   make demo   runs the main job on the embedded demo corpus into ./lake
#   make test   runs the test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
LAKE   ?= ./lake

.PHONY: demo test venv clean-lake

$(BIN)/robosaber: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(BIN)/robosaber

venv: $(BIN)/robosaber

demo: venv
	$(BIN)/robosaber --lake $(LAKE) demo

test: venv
	$(BIN)/python -m pytest

clean-lake:
	rm -rf $(LAKE)
