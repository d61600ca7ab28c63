"""R runs trained at once on stacked parameters: each run's numbers are those it gets alone."""

from __future__ import annotations

import contextlib
import csv
import io
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from uavcb.algos.base import EnvSpec, Rollout, collect_rollout, update_runs
from uavcb.algos.maddpg import MADDPG
from uavcb.algos.ppo import PPO
from uavcb.cli import main
from uavcb.env.core import ACTION_DIM, Task, UVAAEnv
from uavcb.experiments.grid import BUDGETS, Cell
from uavcb.experiments.sweep import Execution, Sweep, _batches, run_sweep
from uavcb.registry import ALGORITHMS, get_algorithm
from uavcb.runs import ConfigError, load_config, load_policy, train_runs
from uavcb.runs.config import build_config

BATCHED = sorted(name for name, spec in ALGORITHMS.items() if spec.batched)
SEEDS = (3, 0, 7, 1)
TASKS = 64
WARM = {"maddpg": ["learner.warmup_transitions=64"]}
"""Per algorithm, what makes it learn from the first epoch (MADDPG: a buffer warm after one)."""


def _envs(algo: str, seeds: tuple[int, ...]) -> tuple[list[UVAAEnv], UVAAEnv, object]:
    config = build_config(algo, overrides=["scenario.num_uavs=4", *WARM.get(algo, [])])
    env_kwargs = {"device": "cpu", "dtype": torch.float32, "config": config.env}
    tasks = [UVAAEnv(config.scenario, num_envs=TASKS, seed=s, **env_kwargs) for s in seeds]
    batch = UVAAEnv(config.scenario, num_envs=TASKS * len(seeds), **env_kwargs)
    return tasks, batch, config


def _train(algo: str, seeds: tuple[int, ...], epochs: int) -> list[list[dict[str, float]]]:
    """Each run's statistics per epoch, and its final actor weights, trained as one batch."""
    task_envs, env, config = _envs(algo, seeds)
    spec = EnvSpec(env.num_agents, env.observation_dim, env.state_dim, ACTION_DIM)
    learner = get_algorithm(algo).build(
        spec,
        config.learner,
        seed=seeds if len(seeds) > 1 else seeds[0],
        device="cpu",
        dtype=torch.float32,
    )
    history = []
    for _ in range(epochs):
        drawn = [e.sample_tasks() for e in task_envs]
        task = Task.concatenate(drawn)
        rollout, _ = collect_rollout(env, learner, task)
        stats = update_runs(learner, rollout)
        rewards = rollout.reward.unflatten(0, (len(seeds), -1))
        history.append(
            [
                {
                    **{k: v for k, v in s.items() if not k.startswith("timers/")},
                    "reward": float(r.mean()),
                }
                for s, r in zip(stats, rewards, strict=True)
            ]
        )
    states = [learner.state_dict(run) for run in range(len(seeds))]
    return history, states


RTOL = 1e-3
"""Tolerance of a run inside a batch against the run alone, relative to each value (1e-6
absolute for values near 0): the per-column reductions over samples vectorise across all R G
columns, so they sum in another order than a run alone (docs/assumptions.md); measured
<= 2e-4 after three epochs."""


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= RTOL * abs(b) + 1e-6


@pytest.mark.parametrize("algo", BATCHED)
def test_a_run_inside_a_batch_of_four_is_the_run_alone(algo: str) -> None:
    batched, states = _train(algo, SEEDS, epochs=3)
    for run, seed in enumerate(SEEDS):
        alone, alone_states = _train(algo, (seed,), epochs=3)
        for epoch, (inside, own) in enumerate(zip(batched, alone, strict=True)):
            assert inside[run].keys() == own[0].keys()
            for key, value in own[0].items():
                assert _close(inside[run][key], value), (epoch, key, inside[run][key], value)
        for name, tensor in alone_states[0]["actor"].items():
            torch.testing.assert_close(states[run]["actor"][name], tensor, rtol=RTOL, atol=1e-5)
        assert torch.equal(states[run]["generator"], alone_states[0]["generator"])


def test_a_run_state_is_a_solo_learners_state() -> None:
    """A batched run saves what a learner of that run alone saves (keys and shapes), and a
    learner of R runs loads the R solo states."""
    _, states = _train("ippo", SEEDS[:2], epochs=1)
    _, alone = _train("ippo", (SEEDS[1],), epochs=1)
    assert states[1].keys() == alone[0].keys()
    for name in ("actor", "critic", "value_normalizer"):
        for key, tensor in alone[0][name].items():
            assert states[1][name][key].shape == tensor.shape, (name, key)
    task_envs, env, config = _envs("ippo", SEEDS[:2])
    spec = EnvSpec(env.num_agents, env.observation_dim, env.state_dim, ACTION_DIM)
    learner = get_algorithm("ippo").build(
        spec, config.learner, seed=SEEDS[:2], device="cpu", dtype=torch.float32
    )
    learner.load_run_state_dicts(states)
    for run in range(2):
        restored = learner.state_dict(run)
        for key, tensor in states[run]["actor_optimizer"]["state"][0].items():
            assert torch.equal(restored["actor_optimizer"]["state"][0][key], tensor), key


# ----------------------------------------------------------------------------- uavcb train --seeds
CLI_TINY = [
    "epochs=5",
    "checkpoint_every=2",
    "eval_every=2",
    "tasks_per_epoch=64",
    "eval_tasks=16",
    "scenario.num_uavs=3",
    "learner.hidden_sizes=[8,8]",
]


def _cli(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(list(argv))
    return code, err.getvalue()


def _seeds_argv(runs_dir: Path, seeds: str, *extra: str, algo: str = "ippo") -> list[str]:
    return [
        "train",
        "--algo",
        algo,
        "--seeds",
        seeds,
        "--no-progress",
        "--no-evaluation",
        *extra,
        f"runs_dir={runs_dir}",
        *CLI_TINY,
        *WARM.get(algo, []),
    ]


def _metrics(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return [{k: v for k, v in row.items() if not k.startswith(WALL_TIME)} for row in rows]


WALL_TIME = ("timers/", "train/episodes_per_s")


def _same_metrics(own_dir: Path, inside_dir: Path) -> None:
    """A run's metrics inside a batch are the run alone's, to the batch tolerance."""
    for row_own, row_inside in zip(_metrics(own_dir), _metrics(inside_dir), strict=True):
        for key, value in row_own.items():
            assert value == row_inside[key] or _close(float(row_inside[key]), float(value)), key


@pytest.mark.parametrize("algo", ["ippo", "maddpg"])
def test_train_seeds_writes_one_ordinary_run_per_seed(tmp_path: Path, algo: str) -> None:
    assert _cli(*_seeds_argv(tmp_path / "b", "0,2", "name=x", algo=algo))[0] == 0
    assert _cli(*_seeds_argv(tmp_path / "a", "2", "name=x", algo=algo))[0] == 0
    for seed in (0, 2):
        run_dir = tmp_path / "b" / f"x-s{seed}"
        config = load_config(run_dir / "config.yaml")
        assert (config.seed, config.name) == (seed, f"x-s{seed}")
        assert len(_metrics(run_dir)) == 5
        load_policy(run_dir)  # an ordinary run directory
    inside, alone = _metrics(tmp_path / "b" / "x-s2"), _metrics(tmp_path / "a" / "x-s2")
    for row_inside, row_alone in zip(inside, alone, strict=True):
        for key, value in row_alone.items():
            assert _close(float(row_inside[key]), float(value)) or value == row_inside[key], key


@pytest.mark.parametrize(("algo", "learner"), [("ippo", PPO), ("maddpg", MADDPG)])
def test_killed_batch_resumes_every_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, algo: str, learner: type
) -> None:
    """A batch interrupted after its epoch-2 checkpoint resumes each run to the metrics of an
    uninterrupted batch, bit for bit; a run of it may also be resumed alone."""
    assert _cli(*_seeds_argv(tmp_path / "straight", "0-1", algo=algo))[0] == 0
    original = learner.update_runs
    calls = {"n": 0}

    def crashing(self: object, rollout: Rollout) -> list[dict[str, float]]:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # the update of epoch 3 never finishes
        return original(self, rollout)

    monkeypatch.setattr(learner, "update_runs", crashing)
    with pytest.raises(KeyboardInterrupt):
        main(_seeds_argv(tmp_path / "killed", "0-1", algo=algo))
    monkeypatch.setattr(learner, "update_runs", original)
    alone = tmp_path / "alone"
    shutil.copytree(tmp_path / "killed", alone)
    assert _cli(*_seeds_argv(tmp_path / "killed", "0-1", "--resume", algo=algo))[0] == 0
    for seed in (0, 1):
        straight = _metrics(tmp_path / "straight" / f"{algo}-s{seed}")
        assert _metrics(tmp_path / "killed" / f"{algo}-s{seed}") == straight
    code, _ = _cli(
        "train",
        "--algo",
        algo,
        "--resume",
        "--no-progress",
        "--no-evaluation",
        f"runs_dir={alone}",
        "seed=1",
        *CLI_TINY,
        *WARM.get(algo, []),
    )
    assert code == 0
    assert len(_metrics(alone / f"{algo}-s1")) == 5


def test_a_run_killed_before_its_first_checkpoint_resumes_from_epoch_0(tmp_path: Path) -> None:
    assert _cli(*_seeds_argv(tmp_path, "0-1", "checkpoint_every=10"))[0] == 0
    straight = _metrics(tmp_path / "ippo-s1")
    shutil.rmtree(tmp_path / "ippo-s1" / "checkpoints")  # killed before its first checkpoint
    (tmp_path / "ippo-s1" / "checkpoints").mkdir()
    assert _cli(*_seeds_argv(tmp_path, "1", "checkpoint_every=10", "--resume"))[0] == 0
    assert len(_metrics(tmp_path / "ippo-s1")) == len(straight)


@pytest.mark.parametrize(
    ("seeds", "extra", "message"),
    [
        ("0-x", (), "--seeds '0-x'"),
        ("3-1", (), "--seeds '3-1'"),
        ("0-1", ("seed=4",), "either as --seeds or as seed="),
    ],
)
def test_bad_seeds_are_one_line(
    tmp_path: Path, seeds: str, extra: tuple[str, ...], message: str
) -> None:
    code, err = _cli(*_seeds_argv(tmp_path, seeds, *extra))
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


# ----------------------------------------------------------------------------- sweeps
def _sweep(name: str) -> Sweep:
    tiny = (*BUDGETS["tiny"].overrides, "tasks_per_epoch=64")
    cells = [
        Cell(name=f"{algo}-s{seed}", algo=algo, overrides=tiny, seed=seed)
        for algo, seed in (("hatrpo-ucb", 0), ("hatrpo-ucb", 1), ("hatrpo-ucb", 2), ("ippo", 0))
    ]
    return Sweep(name, tuple(cells))


@pytest.mark.parametrize("backend", ["serial", "local"])
def test_a_sweep_gives_the_same_runs_batched_or_not(tmp_path: Path, backend: str) -> None:
    """Cells that differ only in seed train as one batch (``batch_runs``): the same finished,
    ordinary runs as one process per cell, to the batch tolerance, and skipped next time."""
    alone = run_sweep(_sweep("s"), tmp_path / "alone", Execution(backend="serial"), progress=False)
    execution = Execution(backend=backend, batch_runs=2, workers=2)
    batched = run_sweep(_sweep("s"), tmp_path / "batched", execution, progress=False)
    assert [r.outcome for r in batched.results] == ["trained"] * 4
    if backend == "local":  # one process per batch of at most 2 cells
        pids = {r.name: r.pid for r in batched.results}
        assert pids["hatrpo-ucb-s0"] == pids["hatrpo-ucb-s1"] != pids["hatrpo-ucb-s2"]
    for own, inside in zip(alone.results, batched.results, strict=True):
        _same_metrics(Path(own.run_dir), Path(inside.run_dir))
    again = run_sweep(_sweep("s"), tmp_path / "batched", execution, progress=False)
    assert [r.outcome for r in again.results] == ["skipped"] * 4


@pytest.mark.parametrize(
    ("algo", "values"),
    [
        (
            "hatrpo-ucb",
            [
                ("env.reward.energy_scale", (1.0, 4.0, 0.25)),
                ("env.reward.to_bs_scale", (0.25, 1.0, 4.0)),
                ("env.reward.cohesion_scale", (4.0, 0.25, 1.0)),
                ("env.reward.weights", ("[100,4,30,12,5]", "[50,4,60,12,5]", "[100,8,30,6,5]")),
                ("env.reward.violation_penalty", (10.0, 5.0, 20.0)),
            ],
        ),
        (
            "hatrpo-ucb-pc",
            [
                ("env.reward.energy_scale", (1.0, 2.0, 0.5)),
                ("scenario.bs_azimuth_range_rad", ("[-3.14,3.14]", "[0,1.5]", "[-1,1]")),
            ],
        ),
        (
            "hatrpo-ucb",
            [
                ("learner.max_kl", (0.001, 0.01, 0.0001)),
                ("learner.critic_lr", (0.005, 0.05, 0.0005)),
            ],
        ),
        (
            "mappo",
            [("learner.actor_lr", (5e-4, 5e-3, 5e-5)), ("learner.critic_lr", (5e-4, 5e-5, 5e-3))],
        ),
        (
            "ippo",
            [("learner.clip_ratio", (0.2, 0.05, 0.5)), ("learner.entropy_coef", (0.01, 0.0, 0.1))],
        ),
        (
            "hatrpo",
            [
                ("learner.fvp_damping", (0.1, 0.01, 0.5)),
                ("learner.accept_ratio", (0.5, 0.1, 0.0)),
                ("learner.backtrack_decay", (0.5, 0.8, 0.3)),
            ],
        ),
    ],
)
def test_runs_of_different_values_train_as_one_batch(
    tmp_path: Path, algo: str, values: list[tuple[str, tuple[float, ...]]]
) -> None:
    """Runs that differ in values a batch may differ in (``runs.loop.batch_values``: the
    reward's scales, weights and penalty, in an unconditioned or a conditioned env, the BS
    azimuths a run draws, learning rates, the KL radius, HATRPO's damping and line search, PPO's
    clip and entropy weight) train in one batch, each with its own value: what each run gets
    alone, to the batch tolerance; a run of the batch saves its own learning rates, and the
    batch resumes."""

    def configs(where: str) -> list:
        return [
            build_config(
                algo,
                None,
                # one seed: the runs differ in their values only
                [f"runs_dir={tmp_path / where}", *CLI_TINY, "seed=0", f"name=v{run}"]
                + [f"{key}={per_run[run]}" for key, per_run in values],
            )
            for run in range(3)
        ]

    batch = train_runs(configs("batch"), progress=False)
    for config, inside in zip(configs("alone"), batch, strict=True):
        (own,) = train_runs([config], progress=False)
        _same_metrics(own, inside)
    rewards = [float(_metrics(run_dir)[-1]["train/reward"]) for run_dir in batch]
    assert len(set(rewards)) == 3  # same seed: each run trained with its own value
    for run_dir, config in zip(batch, configs("batch"), strict=True):
        state = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=False)["learner"]
        for key, _ in values:
            if key.endswith("_lr"):
                name = key.removeprefix("learner.")
                groups = state[name.removesuffix("_lr") + "_optimizer"]["param_groups"]
                assert [g["lr"] for g in groups] == [getattr(config.learner, name)] * len(groups)
    longer = [replace(c, epochs=c.epochs + 2) for c in configs("batch")]
    assert train_runs(longer, resume=True, progress=False) == batch
    assert [len(_metrics(run_dir)) for run_dir in batch] == [7, 7, 7]


def test_a_sweep_batches_cells_that_differ_in_batch_values() -> None:
    tiny = BUDGETS["tiny"].overrides
    cells = []
    for algo, key, value in [
        ("hatrpo-ucb", "env.reward.energy_scale", 1.0),
        ("hatrpo-ucb", "env.reward.energy_scale", 2.0),
        ("hatrpo-ucb", "learner.max_kl", 0.01),
        ("hatrpo-ucb", "learner.hidden_sizes", "[16,16]"),
        ("hatrpo-ucb-pc", "env.reward.energy_scale", 1.0),
        ("hatrpo-ucb-pc", "env.reward.energy_scale", 2.0),
    ]:
        overrides = (*tiny, f"{key}={value}")
        cell = Cell(name=f"{algo}-{key}-{value}", algo=algo, overrides=overrides)
        cells.append((cell, build_config(algo, None, list(overrides))))
    names = [[cell.name for cell, _ in job] for job in _batches(cells, batch_runs=4)]
    # E_ref scales and the KL radius in one batch, a width (a shape) not; a conditioned env's
    # E_ref scales in one batch too (its runs observe their tasks' preferences, not the scale)
    assert names == [
        [cells[0][0].name, cells[1][0].name, cells[2][0].name],
        [cells[3][0].name],
        [cells[4][0].name, cells[5][0].name],
    ]


def test_runs_of_one_batch_differ_only_in_seed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    base = [f"runs_dir={tmp_path}", *CLI_TINY]
    configs = [
        build_config("hatrpo-ucb", None, [*base, "seed=0"]),
        build_config("hatrpo-ucb", None, [*base, "seed=1", "learner.cg_iterations=5"]),
    ]
    with pytest.raises(ConfigError, match="learner.cg_iterations"):
        train_runs(configs, progress=False)
    observed = [  # the largest BS distance normalises the plain observation
        build_config(
            "hatrpo-ucb",
            None,
            [
                *base,
                f"seed={s}",
                "env.observation=plain",
                f"scenario.bs_distance_range_m=[1000,{d}]",
            ],
        )
        for s, d in ((0, 5000), (1, 8000))
    ]
    with pytest.raises(ConfigError, match="scenario.bs_distance_range_m"):
        train_runs(observed, progress=False)
    unbatched_ppo = type("UnbatchedPPO", (PPO,), {"batched": False})
    monkeypatch.setitem(ALGORITHMS, "ippo", replace(ALGORITHMS["ippo"], learner=unbatched_ppo))
    unbatched = [build_config("ippo", None, [*base, f"seed={s}"]) for s in (0, 1)]
    with pytest.raises(ConfigError, match="ippo does not train several runs at once"):
        train_runs(unbatched, progress=False)
    assert not any(tmp_path.iterdir())  # nothing written on bad input
