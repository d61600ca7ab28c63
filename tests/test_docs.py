"""The generated pages of the documentation site (docs/generate.py): the gallery shows every
committed figure with the command that made it, and the API reference has a page per module."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def generate():
    spec = importlib.util.spec_from_file_location("generate", ROOT / "docs" / "generate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_gallery_shows_every_committed_figure(generate) -> None:
    page = generate.gallery_page()
    listed = subprocess.run(
        ["git", "ls-files", "results"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    figures = [name for name in listed if name.endswith(".png")]
    assert figures
    for name in figures:
        assert f":::{{figure}} ../../{name}\n" in page, name
    assert page.count("uavcb reproduce ") == len(figures)


def test_every_module_has_an_api_page(generate, tmp_path: Path) -> None:
    generate.api_pages(tmp_path)
    pages = {path.stem for path in (tmp_path / "api").glob("uavcb*.rst")}
    sources = {
        ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for path in (ROOT / "uavcb").rglob("*.py")
    }
    assert pages == sources


def test_the_committed_leaderboard_is_current(generate, tmp_path: Path) -> None:
    """``results/leaderboard.csv`` is what ``python docs/leaderboard.py`` writes from the
    committed study CSVs now, and its page has a table per budget and task set."""
    leaderboard = generate.leaderboard_module()
    fresh = leaderboard.write_csv(tmp_path / "leaderboard.csv")
    assert fresh.read_text() == (ROOT / "results" / "leaderboard.csv").read_text()
    page = leaderboard.page()
    for heading in ("## quick: evaluation set", "## quick: optimality-gap tasks"):
        assert heading in page
    assert "| stay |" in page


def test_the_configuration_reference_lists_every_key(generate) -> None:
    from uavcb.fields import documented_fields
    from uavcb.registry import ALGORITHMS
    from uavcb.runs import build_config

    page = generate.configuration_page()
    for name, spec in ALGORITHMS.items():
        if spec.trainable:
            for key, _, doc in documented_fields(build_config(name, None, [])):
                assert f"| `{key}` |" in page and doc, (name, key)


def test_the_layouts_page_lists_every_index_and_info_key(generate) -> None:
    """The observation, state and info layouts index by index (issue 26: documented only as
    "5 + 2(N-1) + 3"), generated from the code so that they cannot go stale."""
    from uavcb.env import features, schema

    assert set(schema.INFO_DOCS) == set(schema.INFO_SHAPES)
    page = generate.layouts_page()
    for key in schema.INFO_SHAPES:
        assert f"| `{key}` |" in page, key
    assert "Size O = 2N + 6." in page
    for n in (2, 5, 16):
        assert features.observation_dim("enhanced", n) == 2 * n + 6
        assert features.state_dim("agent_specific", "enhanced", n) == 5 * n + 6
    assert "| 5 .. 2N + 2 | `others` |" in page and "| 4N + 7 .. 5N + 5 | `others` |" in page
    assert "Sizes: EP 4N + 3, agent-specific 5N + 6." in page
