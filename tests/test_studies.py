"""The study registry (``uavcb.studies``): every registered study has the three presets, runs
end to end on its ``tiny`` preset through :func:`uavcb.experiments.runner.reproduce` (figures
as PNG with their CSV, a printed table), takes ``key=value`` overrides of its config, and is
listed by ``uavcb reproduce --list``.

The learning studies share the session's runs root (the ``tiny_context`` fixture), so each of
their tiny runs is trained once in the whole suite (about 0.3 s a run).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest

from uavcb.cli import main
from uavcb.experiments.runner import reproduce
from uavcb.experiments.study import PRESET_NAMES, Study, StudyContext
from uavcb.runs.config import override
from uavcb.studies import STUDIES
from uavcb.validation import InputError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

OVERRIDES: dict[str, tuple[str, str, Any]] = {
    # study -> (an override of its tiny config, the field it sets, the value it gets)
    "energy-speed": ("speeds_mps=[0.0,10.0]", "speeds_mps", (0.0, 10.0)),
    "rate-distance": ("bandwidth_hz=2e7", "bandwidth_hz", 2e7),
    "convergence": ("seeds=3", "seeds", 3),
    "energy": ("seeds=1", "seeds", 1),
    "table3": ("budget=quick", "budget", "quick"),
    "ablation": ("seeds=4", "seeds", 4),
    "hyperparameters": ("budget=paper", "budget", "paper"),
    "phase-error": ("run=runs/x", "run", "runs/x"),
    "sync-energy": ("formation=raa", "formation", "raa"),
    "patterns": ("sources=[laa,raa]", "sources", ("laa", "raa")),
    "optimality-gap": ("runs.HATRPO-UCB=runs/x", "runs", {"HATRPO-UCB": "runs/x"}),
    "position-error": ("sigmas_m=[0.0,0.02]", "sigmas_m", (0.0, 0.02)),
    "reward-scale": ("energy_scales=[0.5,2.0]", "energy_scales", (0.5, 2.0)),
    "scaling": ("num_uavs=[2,4,8]", "num_uavs", (2, 4, 8)),
    "generalisation": ("num_distances=6", "num_distances", 6),
    "versus-stay": ("position_error_std_m=0.05", "position_error_std_m", 0.05),
    "trade-off": ("energy_scales=[0.5,2.0]", "energy_scales", (0.5, 2.0)),
    "geometry-map": ("bands_hz=[433e6]", "bands_hz", (433e6,)),
}
"""One override per registered study (a new study adds its line here)."""


def _study(name: str) -> Study[Any, Any]:
    return STUDIES[name]


def test_every_study_has_an_override_case() -> None:
    assert set(OVERRIDES) == set(STUDIES)
    assert all(name == study.name for name, study in STUDIES.items())


@pytest.mark.parametrize("name", list(STUDIES))
def test_presets_are_tiny_quick_paper(name: str) -> None:
    study = _study(name)
    assert tuple(study.presets) == PRESET_NAMES == ("tiny", "quick", "paper")
    assert study.description and "\n" not in study.description
    for preset in PRESET_NAMES:
        assert study.config(preset) == study.presets[preset]  # no overrides: the preset


@pytest.mark.parametrize("name", list(STUDIES))
def test_tiny_preset_runs_end_to_end(name: str, tiny_context: StudyContext, tmp_path: Path) -> None:
    """``reproduce`` writes every file it names into the study's folder, among them at least
    one PNG figure and one CSV table and the study's resolved config, and returns a non-empty
    summary and no failure."""
    study = _study(name)
    out_dir = tmp_path / name
    (output,) = reproduce([(study, study.config("tiny"))], tiny_context, tmp_path)
    assert (output.study, output.out_dir, output.failure) == (name, out_dir, "")
    assert output.table.strip()
    assert output.written and len(set(output.written)) == len(output.written)
    for path in output.written:
        assert path.parent == out_dir and path.is_file() and path.stat().st_size > 0, path
    pngs = [path for path in output.written if path.suffix == ".png"]
    csvs = [path for path in output.written if path.suffix == ".csv"]
    assert pngs and csvs
    assert out_dir / f"{name.replace('-', '_')}_config.json" in output.written
    for png in pngs:
        assert png.read_bytes()[:8] == PNG_MAGIC, png
    for table in csvs:
        lines = table.read_text(encoding="utf-8").splitlines()
        assert len(lines) >= 2 and "," in lines[0], table  # a header and at least one row


@pytest.mark.parametrize("name", list(STUDIES))
def test_override_sets_one_field_and_keeps_the_others(name: str) -> None:
    study = _study(name)
    item, field, value = OVERRIDES[name]
    tiny = study.presets["tiny"]
    changed = study.config("tiny", [item])
    assert getattr(changed, field) == value != getattr(tiny, field)
    for other in fields(tiny):
        if other.name != field:
            assert getattr(changed, other.name) == getattr(tiny, other.name), other.name
    assert override(tiny, [item]) == changed


@pytest.mark.parametrize("name", list(STUDIES))
@pytest.mark.parametrize(
    ("item", "named"),
    [("no_such_field=1", "no_such_field"), ("no_equals_sign", "key=value")],
)
def test_override_rejects_an_unknown_key_in_one_line(name: str, item: str, named: str) -> None:
    with pytest.raises(InputError, match=named) as raised:
        _study(name).config("tiny", [item])
    assert "\n" not in str(raised.value)


def test_override_reports_a_rejected_value_as_input_error() -> None:
    """A value of the right type that the config's own validation rejects is an InputError
    naming the field, as is a value of the wrong type."""
    rate = _study("rate-distance").presets["tiny"]
    with pytest.raises(InputError, match="bandwidth_hz must be a finite number > 0"):
        override(rate, ["bandwidth_hz=-1"])
    with pytest.raises(InputError, match="bandwidth_hz"):
        override(rate, ["bandwidth_hz=wide"])
    with pytest.raises(InputError, match="preset must be one of tiny, quick, paper"):
        _study("rate-distance").config("huge")
    assert override(rate, []) is rate


def test_reproduce_list_names_every_study_with_its_presets() -> None:
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(["reproduce", "--list"]) == 0
    lines = stdout.getvalue().splitlines()
    names = [line.split()[0] for line in lines if line and not line.startswith(" ")]
    assert names == list(STUDIES)
    presets = [line.split(":", 1)[1].strip() for line in lines if "presets:" in line]
    assert presets == ["tiny, quick, paper"] * len(STUDIES)


def test_reproduce_without_a_study_is_one_line_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["reproduce"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavcb: error: ") and "--list" in err and "\n" not in err


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["reproduce", "all", "seeds=1"], "overrides apply to one study, not to all"),
        (["reproduce", "phase-error", "--seeds", "2"], "study phase-error trains no runs"),
        (["reproduce", "phase-error", "no_such_field=1"], "no_such_field"),
    ],
)
def test_reproduce_bad_selection_is_one_line_usage_error(
    argv: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavcb: error: ") and named in err and "\n" not in err
    assert not any(tmp_path.iterdir())


def test_no_study_imports_another_study() -> None:
    """Studies are declarations: what two studies share lives below them (docs/design.md)."""
    import ast

    import uavcb.studies

    folder = Path(uavcb.studies.__file__).parent
    for module in folder.glob("*.py"):
        if module.name == "__init__.py":
            continue
        tree = ast.parse(module.read_text(encoding="utf-8"))
        imported = [
            node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
        ] + [
            alias.name
            for node in ast.walk(tree)
            if isinstance(node, ast.Import)
            for alias in node.names
        ]
        assert not [name for name in imported if name.startswith("uavcb.studies")], module.name
