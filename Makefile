PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-slow bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/uavcb figure rate-distance
	$(BIN)/uavcb figure energy-speed

test: $(STAMP)
	$(BIN)/pytest

test-slow: $(STAMP)
	$(BIN)/pytest -m slow

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_gain.py

lint: $(STAMP)
	$(BIN)/ruff check uavcb tests benchmarks
	$(BIN)/ruff format --check uavcb tests benchmarks

clean:
	rm -rf $(VENV)
