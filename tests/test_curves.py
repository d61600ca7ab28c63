"""Learning studies (``uavcb.experiments.learning``) end to end on the tiny preset.

One module-wide reproduction of every learning study (:func:`uavcb.experiments.runner.reproduce`: 44
tiny runs, each trained once and shared by the studies that need it, in the session's runs root
of the ``tiny_context`` fixture) feeds the per-study checks; further tests reuse its runs
folder, so their sweeps skip every run.
"""

from __future__ import annotations

import contextlib
import csv
import io
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavcb.cli import main
from uavcb.experiments.grid import GridConfig, Variant
from uavcb.experiments.learning import CurveFigure, LearningStudy
from uavcb.experiments.runner import get_study, reproduce
from uavcb.experiments.stats import load_metrics
from uavcb.experiments.study import StudyContext
from uavcb.studies import STUDIES, ablation, convergence, hyperparameters, table3
from uavcb.studies.convergence import ENERGY_FIGURES
from uavcb.studies.table3 import PAPER_TABLE3, SAFETY_QUANTITIES
from uavcb.validation import InputError

SEEDS = 2
TINY = GridConfig(budget="tiny", seeds=SEEDS)
"""The tiny preset of every learning study."""

EXPECTED: dict[str, dict[str, int]] = {
    # study -> {figure stem: methods drawn}
    # + the stay baseline: a reference line in Fig. 5 (eval), a fixed method in Table III
    "convergence": {"fig5_convergence_eval_reward": 7, "fig5_convergence_train_reward": 6},
    "energy": {"fig6_energy": 6},
    "table3": {"table3_intervals": 9, "table3_flight_paths": 9},
    "ablation": {
        "fig7a_ablation_reward": 5,
        "fig7b_critic_loss_global_state": 3,
        "fig7c_energy_beta": 2,
        "fig8_formation_observation": 2,
    },
    "hyperparameters": {
        "fig9a_optimizer": 4,
        "fig9b_learning_rate": 4,
        "fig9c_kl_threshold": 4,
        "fig9d_neurons": 4,
    },
}


GRIDS: dict[str, tuple[tuple[Variant, ...], tuple[CurveFigure, ...]]] = {
    # study -> (its variants, its learning-curve figures)
    "convergence": (convergence.VARIANTS, convergence.CONVERGENCE_FIGURES),
    "energy": (convergence.VARIANTS, convergence.ENERGY_FIGURES),
    "table3": (table3.VARIANTS, ()),
    "ablation": (ablation.VARIANTS, ablation.FIGURES),
    "hyperparameters": (hyperparameters.VARIANTS, hyperparameters.FIGURES),
}


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def reproduced(tiny_context: StudyContext, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The output root of every learning study reproduced at once on the tiny preset."""
    out = tmp_path_factory.mktemp("curves")
    configs = [(STUDIES[name], STUDIES[name].config("tiny")) for name in EXPECTED]
    outputs = reproduce(configs, tiny_context, out)
    assert [output.study for output in outputs] == list(EXPECTED)
    assert all(output.failure == "" and output.table for output in outputs)
    return out


def test_every_learning_study_is_expected() -> None:
    learning = {name for name, study in STUDIES.items() if study.presets["tiny"] == TINY}
    assert learning == set(EXPECTED) == set(GRIDS)
    assert TINY == GridConfig(budget="tiny", seeds=SEEDS)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_study_writes_each_figure_as_png_and_csv(reproduced: Path, name: str) -> None:
    folder = reproduced / name
    for stem, methods in EXPECTED[name].items():
        assert (folder / f"{stem}.png").stat().st_size > 10_000
        rows = _rows(folder / f"{stem}.csv")
        assert len({row["method"] for row in rows}) == methods
    variants, figures = GRIDS[name]
    for figure in figures:  # every curve figure has its final-value panel
        final = _rows(folder / f"{figure.stem}_final.csv")
        assert {row["panel"] for row in final} == {"Mean", "IQM"}
        assert all(int(row["n_seeds"]) == SEEDS for row in final)
        assert (folder / f"{figure.stem}_final.png").is_file()
    sources = _rows(folder / "sources.csv")
    assert len(sources) == SEEDS * len(variants)
    assert {row["outcome"] for row in sources} <= {"trained", "skipped"}


def test_stay_is_a_reference_line_of_the_eval_reward(reproduced: Path) -> None:
    rows = _rows(reproduced / "convergence" / "fig5_convergence_eval_reward.csv")
    stay = [row for row in rows if row["method"] == "stay"]
    assert {row["kind"] for row in stay} == {"reference"} and len(stay) == 2
    assert len({row["mean"] for row in stay}) == 1  # horizontal
    assert 0 < float(stay[0]["mean"]) < 200


def test_curves_are_the_seed_mean_of_the_runs(reproduced: Path, tiny_context: StudyContext) -> None:
    (figure,) = ENERGY_FIGURES
    rows = [
        row
        for row in _rows(reproduced / "energy" / f"{figure.stem}.csv")
        if row["key"] == "hatrpo-ucb"
    ]
    sweep_dir = tiny_context.runs_dir / TINY.sweep_name
    per_seed = [load_metrics(sweep_dir / f"hatrpo-ucb-s{s}")["eval/energy_j"] for s in (0, 1)]
    expected = np.mean(per_seed, axis=0) / 3  # per UAV, N = 3
    np.testing.assert_allclose([float(row["mean"]) for row in rows], expected, rtol=1e-9)
    assert all(float(r["ci_low"]) <= float(r["mean"]) <= float(r["ci_high"]) for r in rows)


def test_table3_lists_every_method_beside_the_paper(reproduced: Path) -> None:
    folder = reproduced / "table3"
    rows = _rows(folder / "table3.csv")
    # per BS: rate, energy and the safety layer's three quantities
    per_method = 2 * (2 + len(SAFETY_QUANTITIES))
    assert Counter(row["method"] for row in rows) == {
        method: per_method for method in (*PAPER_TABLE3, "stay", "HATRPO-UCB-D")
    }
    by_key = {(r["method"], r["bs"], r["quantity"]): r for r in rows}
    ucb = by_key[("HATRPO-UCB", "2", "energy_j")]
    assert float(ucb["paper"]) == 10261.0 and int(ucb["n_seeds"]) == SEEDS
    laa = by_key[("LAA", "2", "energy_j")]
    assert float(laa["mean"]) == 0.0 and int(laa["n_seeds"]) == 1  # the formation stays
    markdown = (folder / "table3.md").read_text().splitlines()
    stay = by_key[("stay", "1", "energy_j")]
    assert (
        float(stay["mean"]) == 0.0 and float(by_key[("stay", "1", "violated_pairs")]["mean"]) == 0
    )
    assert all(float(by_key[(m, b, "violated_pairs")]["mean"]) == 0 for m, b, _ in by_key)
    assert len(markdown) == 2 + len(PAPER_TABLE3) + 2
    ucb_row = next(line for line in markdown if line.startswith("| HATRPO-UCB |"))
    assert "10261" in ucb_row
    assert any(line.startswith("| HATRPO-UCB-D |") for line in markdown)  # no paper value
    paths = _rows(folder / "table3_flight_paths.csv")
    assert len(paths) == (len(PAPER_TABLE3) + 2) * 3 * 3  # methods (+ stay, ours) x stages x UAVs
    assert {row["stage"] for row in paths} == {"start", "BS 1 formation", "BS 2 formation"}


def test_single_study_from_the_cli_reuses_the_runs(
    reproduced: Path, tiny_context: StudyContext, tmp_path: Path
) -> None:
    runs = tiny_context.runs_dir
    argv = ["reproduce", "energy", "--preset=tiny", f"--seeds={SEEDS}", f"--out={tmp_path}"]
    argv += [f"--runs-dir={runs}", "--backend=serial", "--no-progress"]
    before = {p: p.stat().st_mtime_ns for p in runs.rglob("metrics.csv")}
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(argv) == 0
    folder = tmp_path / "tiny" / "energy"
    assert stdout.getvalue().splitlines()[-1] == f"results in {folder}"
    assert "Flight energy per UAV (J)" in stdout.getvalue()  # the final-value table
    assert (folder / "fig6_energy.png").is_file() and (folder / "fig6_energy.csv").is_file()
    assert {row["outcome"] for row in _rows(folder / "sources.csv")} == {"skipped"}
    assert {p: p.stat().st_mtime_ns for p in runs.rglob("metrics.csv")} == before

    # The library call does the same: the study into a folder of its own.
    (output,) = reproduce([(STUDIES["energy"], TINY)], tiny_context, tmp_path / "lib")
    assert output.out_dir == tmp_path / "lib" / "energy" and output.failure == ""
    assert tmp_path / "lib" / "energy" / "fig6_energy.png" in output.written
    assert {p: p.stat().st_mtime_ns for p in runs.rglob("metrics.csv")} == before


def test_failed_runs_are_named_after_the_others_are_written(
    reproduced: Path,
    tiny_context: StudyContext,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    broken = LearningStudy(
        name="broken",
        description="one good variant, one with a bad override",
        variants=(
            Variant(key="ippo", label="IPPO", algo="ippo"),
            Variant(key="bad", label="bad", algo="ippo", overrides=("learner.bogus=1",)),
        ),
        figures=ENERGY_FIGURES,
    )
    (output,) = reproduce([(broken, broken.config("tiny"))], tiny_context, tmp_path / "lib")
    assert output.failure.startswith("2 of 4 cells failed: ippo+learner.bogus=1-s0: ")
    rows = _rows(tmp_path / "lib" / "broken" / "fig6_energy.csv")
    assert {row["method"] for row in rows} == {"IPPO"}

    # Through the CLI: the outputs are written and printed, then exit status 1 names the runs.
    monkeypatch.setitem(STUDIES, "broken", broken)
    argv = ["reproduce", "broken", "--preset", "tiny", "--out", str(tmp_path / "cli")]
    argv += ["--runs-dir", str(tiny_context.runs_dir), "--backend", "serial", "--no-progress"]
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert captured.out.splitlines()[-1] == f"results in {tmp_path / 'cli' / 'tiny' / 'broken'}"
    (line,) = captured.err.strip().splitlines()[-1:]
    assert line.startswith("uavcb: error: 2 of 4 cells failed: ippo+learner.bogus=1-s0: ")
    assert {
        row["method"] for row in _rows(tmp_path / "cli" / "tiny" / "broken" / "fig6_energy.csv")
    } == {"IPPO"}


def test_unknown_study_or_preset_is_one_line() -> None:
    with pytest.raises(InputError, match="unknown study 'fig42'; known: energy-speed, "):
        get_study(STUDIES, "fig42")
    with pytest.raises(InputError, match="preset must be one of tiny, quick, paper"):
        get_study(STUDIES, "energy").config("huge")
    with pytest.raises(InputError, match="budget"):
        get_study(STUDIES, "energy").config("tiny", ["budget=huge"])
    assert replace(TINY, seeds=3) == get_study(STUDIES, "energy").config("tiny", ["seeds=3"])


def test_a_bad_batch_runs_is_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--batch-runs R`` is the sweep's ``Execution.batch_runs`` (tests/test_sweep.py trains
    with it); R < 1 is refused before anything is written."""
    argv = ["reproduce", "energy", "--preset=tiny", f"--out={tmp_path}", "--backend=serial"]
    argv += [f"--runs-dir={tmp_path / 'runs'}", "--no-progress"]
    assert main([*argv, "--batch-runs=0"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "batch_runs must be an integer >= 1" in error[0]
    assert not (tmp_path / "runs").exists()
