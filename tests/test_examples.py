"""Every script of examples/ runs at its tiny budget (``UAVCB_EXAMPLE_BUDGET=tiny``) and prints
numbers it computed. The docs include them as pages (docs/examples.md)."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NEEDS = {"benchmarl_mappo.py": "benchmarl", "torchrl_own_learner.py": "torchrl"}
"""Example -> the optional extra it imports (skipped without it)."""


def test_every_example_is_short_and_listed_in_the_docs() -> None:
    page = (EXAMPLES.parent / "docs" / "examples.md").read_text()
    scripts = sorted(EXAMPLES.glob("*.py"))
    assert scripts
    for script in scripts:
        assert len(script.read_text().splitlines()) < 60, script.name
        assert f"../examples/{script.name}" in page, f"{script.name} is not in docs/examples.md"


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_example_runs(name, tmp_path, monkeypatch, capsys) -> None:
    if name in NEEDS:
        pytest.importorskip(NEEDS[name])
    monkeypatch.chdir(tmp_path)  # runs/ and BenchMARL's experiment folder go here
    monkeypatch.setenv("UAVCB_EXAMPLE_BUDGET", "tiny")
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    printed = capsys.readouterr().out
    assert re.search(r"\d+\.\d+", printed), printed
