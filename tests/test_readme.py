"""The README's "Use from TorchRL / BenchMARL / PettingZoo / MOMAland" snippets run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## Use from TorchRL / BenchMARL / PettingZoo / MOMAland"


def snippets() -> list[str]:
    """The ``python`` fenced blocks of the section, in order."""
    text = README.read_text()
    start = text.index(SECTION)
    end = text.index("\n## ", start + len(SECTION))
    return re.findall(r"```python\n(.*?)```", text[start:end], flags=re.DOTALL)


def test_the_section_has_one_snippet_per_library():
    blocks = snippets()
    entries = ("make_torchrl_env", "UVAATask", "parallel_env", "LinearizeReward")
    assert len(blocks) == len(entries)
    for block, entry in zip(blocks, entries, strict=True):
        assert entry in block


@pytest.mark.parametrize("index", range(4), ids=["torchrl", "benchmarl", "pettingzoo", "momaland"])
def test_snippet_runs(index, tmp_path, monkeypatch):
    pytest.importorskip("benchmarl")
    monkeypatch.chdir(tmp_path)  # BenchMARL writes its experiment folder here
    exec(compile(snippets()[index], f"README.md snippet {index}", "exec"), {})
