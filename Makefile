PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run figures test test-slow bench lint clean

# pyproject.toml states ranges; constraints.txt pins the exact versions installed here and in CI.
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,ray,slurm]'
	touch $(STAMP)

# The main job: HATRPO-UCB on the quick preset (its own run directory, replaced on each call),
# then its two-BS mission beside the LAA formation, the task set and the decision latency.
run: $(STAMP)
	$(BIN)/uavcb train --algo hatrpo-ucb --preset quick --force name=quick-hatrpo-ucb

figures: $(STAMP)
	$(BIN)/uavcb reproduce rate-distance
	$(BIN)/uavcb reproduce energy-speed

test: $(STAMP)
	$(BIN)/pytest

test-slow: $(STAMP)
	$(BIN)/pytest -m slow

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_gain.py
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_train.py

lint: $(STAMP)
	$(BIN)/ruff check uavcb tests benchmarks
	$(BIN)/ruff format --check uavcb tests benchmarks

clean:
	rm -rf $(VENV)
