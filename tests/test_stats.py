"""Multi-seed statistics (``uavcb.experiments.stats``) on synthetic data with known answers."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from uavcb.experiments.stats import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    aligned_curves,
    bootstrap_interval,
    curve_rows,
    final_rows,
    final_values,
    interval_estimate,
    iqm,
    smooth,
    summary_row,
)


def _write_run(run_dir: Path, columns: dict[str, list[float]], num_uavs: int = 4) -> Path:
    """A run directory with a ``metrics.csv`` (NaN as empty cells) and a minimal config."""
    run_dir.mkdir(parents=True)
    names = list(columns)
    with (run_dir / "metrics.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for values in zip(*columns.values(), strict=True):
            writer.writerow(["" if math.isnan(v) else repr(v) for v in values])
    (run_dir / "config.yaml").write_text(f"scenario:\n  num_uavs: {num_uavs}\n")
    return run_dir


def test_iqm_of_known_sets() -> None:
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm(np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 1e6])) == pytest.approx(3.5)
    assert iqm(np.array([1.0, 2.0, 9.0])) == pytest.approx(4.0)  # < 4 values: the mean
    columns = np.stack([np.arange(1.0, 9.0), 10 * np.arange(1.0, 9.0)], axis=1)
    np.testing.assert_allclose(iqm(columns, axis=0), [4.5, 45.0])


def test_bootstrap_interval_covers_an_exact_mean_and_shrinks_with_more_seeds() -> None:
    true_mean = 80.0

    def seeds(count: int) -> np.ndarray:
        # Symmetric known noise: the sample mean is exactly the true mean.
        noise = np.tile([-3.0, 3.0, -1.0, 1.0], count // 4)
        return true_mean + noise

    widths = []
    for count in (4, 16, 64):
        values = seeds(count)
        assert summary_row(values)["mean"] == pytest.approx(true_mean, abs=1e-12)
        low, high = bootstrap_interval(values)
        assert low < true_mean < high
        widths.append(float(high - low))
    # The width falls as 1 / sqrt(S): 4x the seeds, about half the width.
    assert widths[1] == pytest.approx(widths[0] / 2, rel=0.25)
    assert widths[2] == pytest.approx(widths[1] / 2, rel=0.25)


def test_bootstrap_interval_has_about_its_nominal_coverage() -> None:
    rng = np.random.default_rng(7)
    trials, hits = 200, 0
    for trial in range(trials):
        values = 5.0 + rng.normal(0.0, 2.0, size=10)
        low, high = bootstrap_interval(values, resamples=500, seed=trial)
        hits += bool(low <= 5.0 <= high)
    # The percentile bootstrap under-covers a little at 10 seeds (~91 %); never far.
    assert 0.84 <= hits / trials <= 0.99


def test_bootstrap_of_the_mean_equals_resampling_the_seeds() -> None:
    values = np.random.default_rng(3).normal(size=(5, 7))
    index = np.random.default_rng(BOOTSTRAP_SEED).integers(0, 5, size=(BOOTSTRAP_RESAMPLES, 5))
    direct = np.percentile(values[index].mean(axis=1), [2.5, 97.5], axis=0)
    low, high = bootstrap_interval(values)
    np.testing.assert_allclose(low, direct[0], rtol=1e-12)
    np.testing.assert_allclose(high, direct[1], rtol=1e-12)
    again = bootstrap_interval(values)
    np.testing.assert_array_equal(again[0], low)  # a fixed generator: reproducible bands
    iqm_low, iqm_high = bootstrap_interval(values, "iqm")
    assert np.all(iqm_low <= iqm_high)


def test_single_seed_interval_is_the_value() -> None:
    low, high = bootstrap_interval(np.array([[1.0, 2.0]]))
    np.testing.assert_array_equal(low, [1.0, 2.0])
    np.testing.assert_array_equal(high, [1.0, 2.0])
    row = summary_row([3.0], method="LAA")
    assert (row["mean"], row["ci_low"], row["ci_high"], row["std"], row["n_seeds"]) == (
        3.0,
        3.0,
        3.0,
        0.0,
        1,
    )


def test_bad_statistic_or_confidence_is_rejected() -> None:
    with pytest.raises(ValueError, match="statistic must be one of"):
        bootstrap_interval(np.ones(3), "median")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="confidence must be in"):
        bootstrap_interval(np.ones(3), confidence=1.0)


def test_smooth_is_a_trailing_moving_average() -> None:
    values = np.array([[1.0, 2.0, 3.0, 4.0, 5.0]])
    np.testing.assert_allclose(smooth(values, 2), [[1.0, 1.5, 2.5, 3.5, 4.5]])
    np.testing.assert_allclose(smooth(values, 3), [[1.0, 1.5, 2.0, 3.0, 4.0]])
    np.testing.assert_array_equal(smooth(values, 1), values)


def test_curves_align_on_common_evaluated_epochs(tmp_path: Path) -> None:
    nan = math.nan
    offsets = (-2.0, 0.0, 2.0)
    runs = [
        _write_run(
            tmp_path / f"s{seed}",
            {
                "epoch": [0.0, 1.0, 2.0, 3.0, 4.0],
                "eval/energy_j": [100 + o, nan, 200 + o, nan, 300 + o],
                "train/reward": [1 + o, 2 + o, 3 + o, 4 + o, 5 + o],
            },
        )
        for seed, o in enumerate(offsets)
    ]
    epochs, values = aligned_curves(runs, "eval/energy_j")
    np.testing.assert_array_equal(epochs, [0, 2, 4])
    assert values.shape == (3, 3)
    rows = curve_rows({"a": runs}, {"a": "A"}, "eval/energy_j", per_uav=True)
    assert [row["epoch"] for row in rows] == [0, 2, 4]
    for row, expected in zip(rows, (25.0, 50.0, 75.0), strict=True):  # / N = 4
        assert row["mean"] == pytest.approx(expected)
        assert float(row["ci_low"]) < expected < float(row["ci_high"])
        assert (row["method"], row["n_seeds"]) == ("A", 3)
    # A shorter run limits the common epochs.
    short = _write_run(tmp_path / "short", {"epoch": [0.0, 1.0], "train/reward": [1.0, 2.0]})
    epochs, _ = aligned_curves([*runs, short], "train/reward")
    np.testing.assert_array_equal(epochs, [0, 1])
    with pytest.raises(ValueError, match="no column 'losses/value_loss'"):
        aligned_curves(runs, "losses/value_loss")


def test_final_values_average_the_last_fraction(tmp_path: Path) -> None:
    runs = [
        _write_run(
            tmp_path / f"s{seed}",
            {"epoch": [float(e) for e in range(10)], "train/reward": [e + seed for e in range(10)]},
        )
        for seed in range(4)
    ]
    # The last 20 % of 10 points: epochs 8 and 9, mean 8.5 + seed.
    np.testing.assert_allclose(
        final_values(runs, "train/reward", fraction=0.2), [8.5, 9.5, 10.5, 11.5]
    )
    (row,) = final_rows({"k": runs}, {"k": "K"}, "train/reward", fraction=0.2)
    assert row["mean"] == pytest.approx(10.0)
    assert row["iqm"] == pytest.approx(10.0)  # the middle two of 8.5 ... 11.5
    assert float(row["iqm_ci_low"]) <= float(row["iqm"]) <= float(row["iqm_ci_high"])
    assert row["std"] == pytest.approx(np.std([8.5, 9.5, 10.5, 11.5], ddof=1))


def test_interval_of_runs_by_tasks_resamples_both() -> None:
    """Additive seed and task effects: the bootstrap variance of the mean is
    var(seed) / S + var(task) / K; resampling one factor only would miss the other."""
    rng = np.random.default_rng(3)
    seed_effect, task_effect = rng.normal(0.0, 1.0, 40), rng.normal(0.0, 2.0, 60)
    values = seed_effect[:, None] + task_effect[None, :]
    interval = interval_estimate(values)
    mean, low, high = interval.estimate, interval.low, interval.high
    assert mean == pytest.approx(values.mean())
    assert (interval.n_runs, interval.n_tasks) == (40, 60)
    sd = math.sqrt(seed_effect.var() / 40 + task_effect.var() / 60)
    assert (high - low) / (2 * 1.959964 * sd) == pytest.approx(1.0, abs=0.1)
    one_seed = interval_estimate(values[:1])  # one seed: tasks only
    task_low, task_high = one_seed.low, one_seed.high
    assert (task_high - task_low) / (2 * 1.959964 * task_effect.std() / math.sqrt(60)) == (
        pytest.approx(1.0, abs=0.1)
    )
    constant = interval_estimate(np.full((1, 5), 2.5))
    assert (constant.estimate, constant.low, constant.high) == (2.5, 2.5, 2.5)


def test_interval_of_one_score_per_run_is_the_seed_bootstrap() -> None:
    values = np.random.default_rng(5).normal(size=7)
    interval = interval_estimate(values)
    low, high = bootstrap_interval(values)
    assert (interval.estimate, interval.low, interval.high) == (values.mean(), low, high)
    assert (interval.n_runs, interval.n_tasks) == (7, 1)
    assert interval.columns("reward") == {
        "reward": interval.estimate,
        "reward_ci_low": interval.low,
        "reward_ci_high": interval.high,
    }
    with pytest.raises(ValueError, match="mean interval only"):
        interval_estimate(np.ones((2, 3)), "iqm")
    with pytest.raises(ValueError, match=r"\[R\] or \[R, K\]"):
        interval_estimate(np.ones((2, 3, 4)))
