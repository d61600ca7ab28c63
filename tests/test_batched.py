"""R runs trained at once on stacked parameters: each run's numbers are those it gets alone."""

from __future__ import annotations

import pytest
import torch

from uavcb.algos.base import EnvSpec, collect_rollout, update_runs
from uavcb.env.core import ACTION_DIM, Task, UVAAEnv
from uavcb.registry import ALGORITHMS, get_algorithm
from uavcb.runs.config import build_config

BATCHED = sorted(name for name, spec in ALGORITHMS.items() if spec.batched)
SEEDS = (3, 0, 7, 1)
TASKS = 64


def _envs(algo: str, seeds: tuple[int, ...]) -> tuple[list[UVAAEnv], UVAAEnv, object]:
    config = build_config(algo, overrides=["scenario.num_uavs=4"])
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
        task = Task(*(torch.cat(parts) for parts in zip(*drawn, strict=True)))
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
