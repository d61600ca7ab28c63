"""Reproduction experiments (``uavcb.experiments.reproduce``) end to end on the tiny preset.

One module-wide reproduction of every experiment (``all``: 44 tiny runs, each trained once and
shared by the experiments that need it) feeds the per-experiment checks; further tests reuse
its runs folder, so their sweeps skip every run.
"""

from __future__ import annotations

import argparse
import csv
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from uavcb.experiments import reproduce as reproduce_module
from uavcb.experiments.aggregate import load_metrics
from uavcb.experiments.convergence import ENERGY_FIGURES
from uavcb.experiments.reproduce import (
    EXPERIMENTS,
    Experiment,
    add_arguments,
    reproduce,
    run_from_args,
)
from uavcb.experiments.sweep import Execution, SweepFailed, Variant
from uavcb.experiments.table3 import PAPER_TABLE3

SEEDS = 2

EXPECTED: dict[str, dict[str, int]] = {
    # experiment -> {figure stem: methods drawn}
    "convergence": {"fig5_convergence_eval_reward": 5, "fig5_convergence_train_reward": 5},
    "energy": {"fig6_energy": 5},
    "table3": {"table3_intervals": 7, "table3_flight_paths": 7},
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


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``(output root, runs root)`` of ``reproduce all`` on the tiny preset."""
    base = tmp_path_factory.mktemp("reproduce")
    serial = Execution(backend="serial")
    root = reproduce("all", "tiny", SEEDS, base / "out", base / "runs", serial, progress=False)
    return root, base / "runs"


def test_every_experiment_is_expected() -> None:
    assert set(EXPECTED) == set(EXPERIMENTS)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_experiment_writes_each_figure_as_png_and_csv(
    reproduced: tuple[Path, Path], name: str
) -> None:
    folder = reproduced[0] / name
    for stem, methods in EXPECTED[name].items():
        assert (folder / f"{stem}.png").stat().st_size > 10_000
        rows = _rows(folder / f"{stem}.csv")
        assert len({row["method"] for row in rows}) == methods
    for figure in EXPERIMENTS[name].figures:  # every curve figure has its final-value panel
        final = _rows(folder / f"{figure.stem}_final.csv")
        assert {row["panel"] for row in final} == {"Mean", "IQM"}
        assert all(int(row["n_seeds"]) == SEEDS for row in final)
        assert (folder / f"{figure.stem}_final.png").is_file()
    sources = _rows(folder / "sources.csv")
    assert len(sources) == SEEDS * len(EXPERIMENTS[name].variants)
    assert {row["outcome"] for row in sources} <= {"trained", "skipped"}


def test_curves_are_the_seed_mean_of_the_runs(reproduced: tuple[Path, Path]) -> None:
    (figure,) = ENERGY_FIGURES
    rows = [
        row
        for row in _rows(reproduced[0] / "energy" / f"{figure.stem}.csv")
        if row["key"] == "hatrpo-ucb"
    ]
    sweep_dir = reproduced[1] / "reproduce-tiny"
    per_seed = [load_metrics(sweep_dir / f"hatrpo-ucb-s{s}")["eval/energy_j"] for s in (0, 1)]
    expected = np.mean(per_seed, axis=0) / 3  # per UAV, N = 3
    np.testing.assert_allclose([float(row["mean"]) for row in rows], expected, rtol=1e-9)
    assert all(float(r["ci_low"]) <= float(r["mean"]) <= float(r["ci_high"]) for r in rows)


def test_table3_lists_every_method_beside_the_paper(reproduced: tuple[Path, Path]) -> None:
    folder = reproduced[0] / "table3"
    rows = _rows(folder / "table3.csv")
    assert Counter(row["method"] for row in rows) == {method: 4 for method in PAPER_TABLE3}
    by_key = {(r["method"], r["bs"], r["quantity"]): r for r in rows}
    ucb = by_key[("HATRPO-UCB", "2", "energy_j")]
    assert float(ucb["paper"]) == 10261.0 and int(ucb["n_seeds"]) == SEEDS
    laa = by_key[("LAA", "2", "energy_j")]
    assert float(laa["mean"]) == 0.0 and int(laa["n_seeds"]) == 1  # the formation stays
    markdown = (folder / "table3.md").read_text().splitlines()
    assert len(markdown) == 2 + len(PAPER_TABLE3)
    assert markdown[-1].startswith("| HATRPO-UCB |") and "10261" in markdown[-1]
    paths = _rows(folder / "table3_flight_paths.csv")
    assert len(paths) == len(PAPER_TABLE3) * 3 * 3  # methods x stages x UAVs
    assert {row["stage"] for row in paths} == {"start", "BS 1 formation", "BS 2 formation"}


def test_single_experiment_from_cli_arguments_reuses_the_runs(
    reproduced: tuple[Path, Path], tmp_path: Path
) -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(
        [
            "energy",
            "--preset=tiny",
            f"--seeds={SEEDS}",
            f"--out={tmp_path}",
            f"--runs-dir={reproduced[1]}",
            "--backend=serial",
            "--no-progress",
        ]
    )
    before = {p: p.stat().st_mtime_ns for p in reproduced[1].rglob("metrics.csv")}
    folder = run_from_args(args)
    assert folder == tmp_path / "reproduce-tiny" / "energy"
    assert (folder / "fig6_energy.png").is_file() and (folder / "fig6_energy.csv").is_file()
    assert {row["outcome"] for row in _rows(folder / "sources.csv")} == {"skipped"}
    assert {p: p.stat().st_mtime_ns for p in reproduced[1].rglob("metrics.csv")} == before

    # One subcommand per experiment (``uavcb reproduce energy ...``): no positional argument.
    group = argparse.ArgumentParser().add_subparsers(dest="study")
    add_arguments(group.add_parser("energy"), positional=False)
    args = group.choices["energy"].parse_args(
        ["--preset=tiny", f"--out={tmp_path / 'sub'}", f"--runs-dir={reproduced[1]}"]
        + ["--backend=serial", "--no-progress"]
    )
    assert not hasattr(args, "experiment")
    assert run_from_args(args, "energy") == tmp_path / "sub" / "reproduce-tiny" / "energy"


def test_failed_runs_are_named_after_the_others_are_written(
    reproduced: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    broken = Experiment(
        name="broken",
        description="one good variant, one with a bad override",
        variants=(
            Variant(key="ippo", label="IPPO", algo="ippo"),
            Variant(key="bad", label="bad", algo="ippo", overrides=("learner.bogus=1",)),
        ),
        figures=ENERGY_FIGURES,
    )
    monkeypatch.setitem(reproduce_module.EXPERIMENTS, "broken", broken)
    with pytest.raises(SweepFailed, match=r"2 of 4 cells failed: ippo\+learner\.bogus=1-s0: "):
        reproduce("broken", "tiny", SEEDS, tmp_path, reproduced[1], Execution(backend="serial"))
    rows = _rows(tmp_path / "reproduce-tiny" / "broken" / "fig6_energy.csv")
    assert {row["method"] for row in rows} == {"IPPO"}


def test_unknown_experiment_or_preset_is_one_line() -> None:
    with pytest.raises(ValueError, match="experiment must be one of convergence, "):
        reproduce("fig42", "tiny", 1, Path("."), Path("."))
    with pytest.raises(ValueError, match="preset must be one of tiny, quick, paper"):
        reproduce("energy", "huge", 1, Path("."), Path("."))
