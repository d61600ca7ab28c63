"""Generalisation study: tasks, the training split, observations out of range, statistics, CLI."""

from __future__ import annotations

import csv
import io
import math
from contextlib import redirect_stdout
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from uavcb.cli import main
from uavcb.env.core import EnvConfig, UVAAEnv
from uavcb.env.features import EnhancedLayout, observation_bounds
from uavcb.runs import make_env
from uavcb.scenario import Scenario
from uavcb.studies.generalisation import (
    FIGURES,
    GENERALISATION,
    GENERALISATION_PRESETS,
    GeneralisationConfig,
    evaluation_tasks,
)

TINY = GENERALISATION_PRESETS["tiny"]
WRAPPED = replace(  # a held-out sector across azimuth 0, training across +-pi
    TINY,
    train_azimuth_range_rad=(math.pi / 4, 7 * math.pi / 4),
    heldout_azimuth_range_rad=(-math.pi / 4, math.pi / 4),
)
METHODS = {"LAA", "RAA", "stay", "MAPPO", "HATRPO-UCB"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _offset_rad(azimuth: np.ndarray, low: float, slack: float = 1e-5) -> np.ndarray:
    """Azimuth measured counter-clockwise from ``low``, in [-slack, 2 pi - slack) (a value
    rounded just below ``low`` stays near 0)."""
    return np.mod(azimuth - low + slack, 2 * math.pi) - slack


def _strictly_inside(azimuth: np.ndarray, sector: tuple[float, float], margin: float) -> np.ndarray:
    offset = _offset_rad(azimuth, sector[0])
    return (offset > margin) & (offset < sector[1] - sector[0] - margin)


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """``(out, runs root, stdout)`` of ``uavcb reproduce generalisation --preset tiny``."""
    base = tmp_path_factory.mktemp("generalisation")
    argv = ["reproduce", "generalisation", "--preset", "tiny", "--seeds", "1"]
    paths = ["--out", str(base / "out"), "--runs-dir", str(base / "runs")]
    stdout = io.StringIO()
    with redirect_stdout(stdout):
        assert main([*argv, *paths, "--backend", "serial", "--no-progress"]) == 0
    return base / "out" / "tiny" / "generalisation", base / "runs", stdout.getvalue()


def test_tiny_preset_writes_every_figure_with_its_csv(study: tuple[Path, Path, str]) -> None:
    out, runs, stdout = study
    for figure in FIGURES:
        png = out / f"{figure.stem}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000
        rows = _rows(out / f"{figure.stem}.csv")
        assert {row["metric"] for row in rows} == {figure.metric}
        assert {row["method"] for row in rows} == METHODS
        assert {row["azimuths"] for row in rows} == {"seen", "held-out"}
        # every method at every distance in both groups, from finite values
        assert len(rows) == len(METHODS) * 2 * TINY.num_distances
        assert all(math.isfinite(float(row["mean"])) for row in rows)
        assert all(float(r["ci_low"]) <= float(r["mean"]) <= float(r["ci_high"]) for r in rows)
    relative = _rows(out / "relative_rate_vs_distance.csv")
    assert all(float(row["mean"]) == 1.0 for row in relative if row["method"] == "LAA")
    sources = _rows(out / "sources.csv")
    assert {row["outcome"] for row in sources} == {"trained"}
    assert all(Path(row["run_dir"]).parent == runs / "generalisation-tiny" for row in sources)
    assert "rate / LAA" in stdout and "HATRPO-UCB" in stdout
    assert stdout.splitlines()[-1] == f"results in {out}"


def test_summary_splits_distances_below_inside_and_above_training(
    study: tuple[Path, Path, str],
) -> None:
    summary = _rows(study[0] / "generalisation_summary.csv")
    bands = {
        (row["distance_band"], row["distance_low_m"], row["distance_high_m"]) for row in summary
    }
    distances = TINY.distances_m  # 0.5, 1.71, 5.85, 20 km
    assert bands == {
        ("below", repr(distances[0]), repr(distances[0])),
        ("in range", repr(distances[1]), repr(distances[2])),
        ("above", repr(distances[3]), repr(distances[3])),
    }
    assert len(summary) == len(METHODS) * 7 * 2 * 3  # methods x metrics x groups x bands
    assert {row["n_tasks"] for row in summary} == {str(TINY.tasks_per_distance)}


@pytest.mark.parametrize("config", [TINY, WRAPPED], ids=["default", "wrapped"])
def test_evaluation_tasks_lie_at_the_requested_distances_and_azimuths(
    config: GeneralisationConfig,
) -> None:
    scenario = Scenario(num_uavs=3)
    tasks = evaluation_tasks(config, scenario)
    g, d, k = tasks.shape
    assert (g, d, k) == (2, config.num_distances, config.tasks_per_distance)
    bs = tasks.task.bs_position.reshape(g, d, k, 3).numpy()
    horizontal = np.hypot(bs[..., 0], bs[..., 1])
    expected = np.broadcast_to(np.array(config.distances_m)[None, :, None], (g, d, k))
    np.testing.assert_allclose(horizontal, expected, rtol=1e-12)
    assert np.all(bs[..., 2] == 0.0)
    assert config.distances_m[0] == pytest.approx(config.eval_distance_range_m[0])
    assert config.distances_m[-1] == pytest.approx(config.eval_distance_range_m[1])
    azimuth = np.arctan2(bs[..., 1], bs[..., 0])
    seen, heldout = config.train_azimuth_range_rad, config.heldout_azimuth_range_rad
    margin = 0.4 * (heldout[1] - heldout[0]) / k  # tasks sit at (k + 1/2) / K of the sector
    assert _strictly_inside(azimuth[0], seen, margin).all()
    assert _strictly_inside(azimuth[1], heldout, margin).all()
    assert not _strictly_inside(azimuth[1], seen, 0.0).any()
    # one start per task index, shared by every distance and group (paired design)
    start = tasks.task.start_positions.reshape(g, d, k, 3, 3)
    assert torch.equal(start, start[:1, :1].expand_as(start))
    assert len({tuple(row) for row in start[0, 0].flatten(1).tolist()}) == k


@pytest.mark.parametrize("config", [TINY, WRAPPED], ids=["default", "wrapped"])
def test_heldout_azimuths_are_never_sampled_in_training(
    config: GeneralisationConfig, tmp_path: Path
) -> None:
    cells = GENERALISATION.grid(config).all_cells
    assert {cell.algo for cell in cells} == {"mappo", "hatrpo-ucb"}
    for cell in cells:
        run = cell.config(tmp_path)
        assert run.scenario.bs_azimuth_range_rad == config.train_azimuth_range_rad
        assert run.scenario.bs_distance_range_m == config.train_distance_range_m
        env = make_env(run, 1, seed=cell.seed)
        bs = env.sample_bs_positions(4096).double().numpy()  # what train() draws each epoch
        azimuth = np.arctan2(bs[:, 1], bs[:, 0])
        assert not _strictly_inside(azimuth, config.heldout_azimuth_range_rad, 1e-5).any()
        offset = _offset_rad(azimuth, config.train_azimuth_range_rad[0])
        width = config.train_azimuth_range_rad[1] - config.train_azimuth_range_rad[0]
        assert offset.max() <= width + 1e-5
        assert offset.min() < 0.01 and offset.max() > width - 0.01  # and reaches both ends
        distance = np.hypot(bs[:, 0], bs[:, 1])
        assert distance.min() >= 1000.0 - 1e-3 and distance.max() <= 10000.0 + 1e-2


def test_out_of_range_bs_gives_finite_unclipped_observations() -> None:
    """The paper's swarm (N = 16) on BSs at 0.5-20 km: observations finite, in their bounds,
    and the BS polar angle (the only distance-dependent feature) equal to its exact value."""
    config = GENERALISATION_PRESETS["quick"]
    scenario = Scenario()
    tasks = evaluation_tasks(config, scenario)
    env = UVAAEnv(scenario, num_envs=tasks.size, dtype=torch.float64)
    obs = env.reset(task=tasks.task).obs
    low, high = observation_bounds("enhanced", scenario.num_uavs)
    assert torch.isfinite(obs).all()
    assert ((obs >= low) & (obs <= high)).all()
    start, bs = tasks.task.start_positions, tasks.task.bs_position.unsqueeze(1)
    horizontal = torch.linalg.vector_norm(bs[..., :2] - start[..., :2], dim=-1)
    exact = (math.pi / 2 + torch.atan(start[..., 2] / horizontal)) / math.pi
    torch.testing.assert_close(obs[..., EnhancedLayout.theta], exact, rtol=1e-12, atol=1e-12)
    far = tasks.distance_m.reshape(-1) == max(config.distances_m)
    near = tasks.distance_m.reshape(-1) == min(config.distances_m)
    assert obs[far, :, EnhancedLayout.theta].max() < 0.5025  # training (1-10 km): >= 0.503
    assert obs[near, :, EnhancedLayout.theta].min() > 0.55  # training: <= 0.541
    plain = UVAAEnv(
        scenario, num_envs=tasks.size, dtype=torch.float64, config=EnvConfig(observation="plain")
    )
    bs_coordinates = plain.reset(task=tasks.task).obs[:, 0, -3:]
    torch.testing.assert_close(bs_coordinates, tasks.task.bs_position / 10000.0)  # 2.0 at 20 km


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"budget": "huge"}, "budget"),
        ({"seeds": 0}, "seeds"),
        ({"num_distances": 1}, "num_distances"),
        ({"tasks_per_distance": 0}, "tasks_per_distance"),
        ({"eval_distance_range_m": (0.0, 100.0)}, "eval_distance_range_m"),
        ({"train_distance_range_m": (2000.0, 1000.0)}, "train_distance_range_m"),
        ({"train_azimuth_range_rad": (0.0, 7.0)}, "train_azimuth_range_rad"),
        ({"heldout_azimuth_range_rad": (0.0, math.pi)}, "heldout_azimuth_range_rad"),
        # (-2 pi, -3 pi / 2) is (0, pi / 2) modulo 2 pi: inside the training range
        ({"heldout_azimuth_range_rad": (-2 * math.pi, -1.5 * math.pi)}, "heldout_azimuth"),
    ],
)
def test_bad_config_is_a_one_line_error_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field) as error:
        GeneralisationConfig(**changes)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(("option", "field"), [("--seeds", "seeds"), ("--workers", "workers")])
def test_cli_bad_option_is_one_line_usage_error(
    option: str, field: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "generalisation", "--preset", "tiny", option, "0"]
    assert main([*argv, "--out", str(tmp_path), "--runs-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uavcb: error:") and field in err and "\n" not in err
    assert not any(tmp_path.iterdir())
