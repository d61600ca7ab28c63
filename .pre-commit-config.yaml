# pre-commit (https://pre-commit.com): `pre-commit install` once, then every commit is linted.
# The hooks run the venv's own ruff and mypy (the versions constraints.txt pins), so the
# checks are the ones `make lint` and CI run.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy uavcb
        entry: .venv/bin/mypy uavcb
        language: system
        pass_filenames: false
        types: [python]
