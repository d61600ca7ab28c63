PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run figures test test-slow bench lint docs clean

# pyproject.toml states ranges; constraints.txt pins the exact versions installed here and in CI.
# The integration tests need TorchRL, BenchMARL and hydra. BenchMARL goes in with --no-deps and
# its runtime dependencies by hand: it also lists torchvision and av (video logging only), and
# PyPI's torchvision is a CUDA build that does not import beside the CPU torch. `pip check` must
# then report nothing but those two. MOMAland (uavcb.env.momaland) likewise: its API needs only
# PettingZoo, Gymnasium, NumPy and requests; wandb, pygame and PyOpenGL serve its own
# environments and scripts.
BENCHMARL_DEPS := 'torchrl>=0.11.1,<0.12' 'tensordict>=0.11' 'hydra-core>=1.3'
MOMALAND_DEPS := 'requests>=2'
PIP_CHECK_ALLOWED := ^No broken requirements found|^benchmarl [0-9.]+ requires (torchvision|av),|^momaland [0-9.]+ requires (wandb|pygame|pyopengl|pyopengl-accelerate),

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev,docs,ray,slurm,torchrl]' $(BENCHMARL_DEPS) $(MOMALAND_DEPS)
	$(BIN)/pip install --quiet -c constraints.txt --no-deps benchmarl momaland
	$(BIN)/pip check | grep -v -E '$(PIP_CHECK_ALLOWED)'; test $$? -eq 1 \
		|| { echo 'pip check: broken requirements (above)'; exit 1; }
	touch $(STAMP)

# The main job: HATRPO-UCB on the quick preset (its own run directory, replaced on each call),
# then its two-BS mission beside the LAA formation, the task set and the decision latency.
run: $(STAMP)
	$(BIN)/uavcb train --algo hatrpo-ucb-d --preset quick --force --no-evaluation name=quick-hatrpo-ucb-d
	$(BIN)/uavcb train --algo hatrpo-ucb --preset quick --force --no-evaluation name=quick-hatrpo-ucb
	$(BIN)/uavcb evaluate runs/quick-hatrpo-ucb-d runs/quick-hatrpo-ucb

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
	$(BIN)/python benchmarks/bench_fvp.py
	$(BIN)/python benchmarks/bench_safety.py

lint: $(STAMP)
	$(BIN)/ruff check uavcb tests benchmarks docs examples
	$(BIN)/ruff format --check uavcb tests benchmarks docs examples
	$(BIN)/mypy

# The documentation site (docs/conf.py): every warning is an error; the gallery and the API
# pages are generated during the build (docs/_generated/, git-ignored). Output: docs/_build/html.
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

clean:
	rm -rf $(VENV) docs/_build docs/_generated
