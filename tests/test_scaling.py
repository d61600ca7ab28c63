"""Scaling study (``uavcb.studies.scaling``): the tiny preset end to end through the CLI, the
power-law fit, the peak memory in ``summary.json``, one process per cell on the local backend,
and the N = 64 scenario with the documented observation and state sizes."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from uavcb.cli import main
from uavcb.env.core import UVAAEnv
from uavcb.experiments.grid import BUDGETS, Cell
from uavcb.experiments.stats import fit_power_law
from uavcb.experiments.sweep import Execution, Sweep, run_sweep
from uavcb.physics.array import pairwise_distances
from uavcb.runs import build_config, train
from uavcb.scenario import Scenario
from uavcb.studies.scaling import SCALING_PRESETS, ScalingConfig

TINY = SCALING_PRESETS["tiny"]
TINY_BUDGET = BUDGETS[TINY.budget].overrides


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The tiny preset through the CLI (serial backend): its output folder and stdout."""
    root = tmp_path_factory.mktemp("scaling")
    argv = ["reproduce", "scaling", "--preset", "tiny", "--backend", "serial", "--no-progress"]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        status = main([*argv, "--out", str(root / "out"), "--runs-dir", str(root / "runs")])
    assert status == 0
    return root / "out" / "tiny" / "scaling", stdout.getvalue()


def test_tiny_preset_writes_every_figure_and_table(tiny: tuple[Path, str]) -> None:
    out, stdout = tiny
    for stem in ("metrics_vs_n", "timers_vs_n", "memory_vs_n", "latency_vs_n"):
        assert (out / f"{stem}.png").stat().st_size > 0 and (out / f"{stem}.csv").is_file()
    runs = _read(out / "runs.csv")
    methods = {(row["method"], int(row["num_uavs"])) for row in runs}
    assert methods == {(m, n) for m in ("HATRPO-UCB", "MAPPO", "LAA") for n in TINY.num_uavs}
    sweep_folders = {Path(row["run_dir"]).parent.name for row in runs if row["run_dir"]}
    assert sweep_folders == {TINY.sweep_name} == {"scaling-tiny"}
    slopes = _read(out / "slopes.csv")
    fitted = {(row["quantity"], row["method"]) for row in slopes if row["range"] == "all"}
    assert {("actor_update_s", "HATRPO-UCB"), ("parameters", "MAPPO")} <= fitted
    assert ("latency_ms_single_task", "LAA") in fitted
    assert "Fitted exponents" in stdout and "HATRPO-UCB" in stdout
    assert stdout.splitlines()[-1] == f"results in {out}"


def test_sizes_follow_the_documented_layouts(tiny: tuple[Path, str]) -> None:
    """O = 5 + 2 (N - 1) + 3 (paper Eq. 11); the agent-specific state 4 N + 3 + 4 + (N - 1)
    (HATRPO-UCB), the EP state 4 N + 3 (MAPPO, whose shared networks also read an N-long
    one-hot id); a rollout holds obs, state, next obs and next state of every agent, 4 actions,
    a log-probability and a reward, in float32."""
    batch = 16  # the tiny preset's tasks per epoch
    rows = _read(tiny[0] / "sizes.csv")
    assert len(rows) == 3 * len(TINY.num_uavs)
    for row in rows:
        n, obs, state = int(row["num_uavs"]), int(row["obs_dim"]), int(row["state_dim"])
        assert obs == 5 + 2 * (n - 1) + 3
        assert state == (4 * n + 3 + 4 + (n - 1) if row["method"] == "HATRPO-UCB" else 4 * n + 3)
        if row["method"] == "LAA":
            continue
        ids = n if row["method"] == "MAPPO" else 0
        assert (int(row["actor_input"]), int(row["critic_input"])) == (obs + ids, state + ids)
        expected = batch * n * (2 * obs + 2 * state + 4 + 1 + 1) * 4
        assert float(row["rollout_mib"]) * 2**20 == pytest.approx(expected)


def test_power_law_fit_recovers_a_known_exponent_with_calibrated_intervals() -> None:
    """y = 0.02 N^1.7 with 5 % log-normal noise, 3 seeds at 5 sizes, 1000 replications: the
    exponent is unbiased and its 95 % t-interval covers 1.7 in 95 % of them (3 binomial s.d.)."""
    rng = np.random.default_rng(0)
    n = np.repeat([4.0, 8.0, 16.0, 32.0, 64.0], 3)
    fits = [
        fit_power_law(n, 0.02 * n**1.7 * np.exp(rng.normal(0.0, 0.05, n.size))) for _ in range(1000)
    ]
    assert np.mean([fit.slope.estimate for fit in fits]) == pytest.approx(1.7, abs=0.003)
    assert np.mean([fit.intercept for fit in fits]) == pytest.approx(math.log(0.02), abs=0.01)
    coverage = np.mean([fit.slope.low < 1.7 < fit.slope.high for fit in fits])
    assert 0.93 <= coverage <= 0.97
    exact = fit_power_law([2, 3], [5 * 2**2.5, 5 * 3**2.5])
    assert exact.slope.estimate == pytest.approx(2.5) and math.isnan(exact.slope.low)
    with pytest.raises(ValueError, match="two distinct N"):
        fit_power_law([4, 8], [1.0, -1.0])


def test_summary_records_peak_memory(tmp_path: Path) -> None:
    overrides = [*TINY_BUDGET, "scenario.num_uavs=2", f"runs_dir={tmp_path}"]
    run_dir = train(build_config("mappo", None, overrides), progress=False)
    memory = json.loads((run_dir / "summary.json").read_text())["memory"]
    assert 100 < memory["start_rss_mib"] <= memory["peak_rss_mib"] < 1e5
    assert memory["rollout_bytes"] == 16 * 2 * (2 * 10 + 2 * 11 + 4 + 1 + 1) * 4


@pytest.mark.slow  # two worker start-ups (torch imports): ~5 s
def test_local_backend_runs_every_cell_in_a_fresh_process(tmp_path: Path) -> None:
    overrides = (*TINY_BUDGET, "scenario.num_uavs=2", "epochs=1", "checkpoint_every=1")
    cells = tuple(
        Cell(name=f"mappo-s{seed}", algo="mappo", overrides=overrides, seed=seed)
        for seed in range(2)
    )
    report = run_sweep(
        Sweep("s", cells), tmp_path, Execution(backend="local", workers=1), progress=False
    )
    pids = [result.pid for result in report.results]
    assert all(result.outcome == "trained" for result in report.results)
    assert os.getpid() not in pids
    if sys.version_info >= (3, 11):  # max_tasks_per_child; on 3.10 one worker runs both
        assert len(set(pids)) == 2


def test_the_paper_box_holds_64_uavs_apart_by_d_min() -> None:
    scenario = Scenario(num_uavs=64)
    assert scenario.lattice_capacity >= 64
    assert (64 - 1) * scenario.d_min_m <= scenario.area_length_m  # LAA's line fits the area
    env = UVAAEnv(scenario, num_envs=64, seed=0)
    distances = pairwise_distances(env.sample_positions(64))
    off_diagonal = ~torch.eye(64, dtype=torch.bool)
    assert float(distances[:, off_diagonal].min()) >= scenario.d_min_m
    assert (env.observation_dim, env.state_dim) == (5 + 2 * 63 + 3, 4 * 64 + 3 + 4 + 63)


def test_bad_configs_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="num_uavs"):
        ScalingConfig(num_uavs=(8, 4), budget=TINY.budget)
    with pytest.raises(ValueError, match="num_uavs"):
        ScalingConfig(num_uavs=(1, 4), budget=TINY.budget)
    with pytest.raises(ValueError, match="budget"):
        ScalingConfig(budget="huge")
    assert main(["reproduce", "scaling", "--preset", "huge", "--out", str(tmp_path)]) == 2
    assert main(["reproduce", "scaling", "num_uavs=[8,4]", "--out", str(tmp_path)]) == 2
    assert not any(tmp_path.iterdir())
