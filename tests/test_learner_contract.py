"""What every trainable learner of the registry promises the training loop (``Learner``):
shapes of actions and statistics, determinism under a seed, an exact state-dict round trip and
one-line errors for bad shared hyperparameters. Parametrised over ``ALGORITHMS``, as BenchMARL's
tests are: a new learner gets these checks by its registry line alone."""

from __future__ import annotations

import dataclasses
import io
import math
from typing import Any

import pytest
import torch

from uavcb.algos.base import EnvSpec, Learner, Rollout, collect_rollout
from uavcb.env import UVAAEnv
from uavcb.env.core import ACTION_DIM
from uavcb.registry import ALGORITHMS, AlgorithmSpec
from uavcb.runs.config import build_config
from uavcb.scenario import Scenario

TRAINABLE = sorted(name for name, spec in ALGORITHMS.items() if spec.trainable)
NUM_UAVS, TASKS = 3, 32
SMALL = {"hidden_sizes": (16, 16), "warmup_transitions": 0, "batch_size": 32}
"""Small networks; off-policy learners update from the first batch."""


def _config(spec: AlgorithmSpec, **options: Any) -> Any:
    config = spec.config_factory()
    fields = {field.name for field in dataclasses.fields(config)}
    small = {k: v for k, v in SMALL.items() if k in fields}
    return dataclasses.replace(config, **{**small, **options})


def _setup(name: str, seed: int = 0) -> tuple[UVAAEnv, Learner]:
    spec = ALGORITHMS[name]
    env = UVAAEnv(
        Scenario(num_uavs=NUM_UAVS),
        num_envs=TASKS,
        seed=0,
        config=build_config(name).env,
    )
    env_spec = EnvSpec(NUM_UAVS, env.observation_dim, env.state_dim, ACTION_DIM, env.scenario)
    learner = spec.build(env_spec, _config(spec), seed=seed, device="cpu", dtype=torch.float32)
    return env, learner


def _without_timers(stats: dict[str, float]) -> dict[str, float]:
    return {k: v for k, v in stats.items() if not k.startswith("timers/")}


def _parameters(learner: Learner) -> list[torch.Tensor]:
    return [p for name in ("actor", "critic") for p in getattr(learner, name).parameters()]


@pytest.mark.parametrize("name", TRAINABLE)
def test_act_and_update_shapes(name: str) -> None:
    env, learner = _setup(name)
    observation = env.reset()
    for deterministic in (False, True):
        output = learner.act(observation.obs, observation.state, deterministic=deterministic)
        assert output.actions.shape == (TASKS, NUM_UAVS, ACTION_DIM)
        assert output.log_prob.shape == (TASKS, NUM_UAVS)
        assert torch.isfinite(output.actions).all() and torch.isfinite(output.log_prob).all()
    deterministic = learner.act(observation.obs, observation.state, deterministic=True)
    assert ((deterministic.actions >= 0) & (deterministic.actions <= 1)).all()
    rollout, _ = collect_rollout(env, learner)
    stats = learner.update(rollout)
    assert {"timers/actor_update_s", "timers/critic_update_s"} <= set(stats)
    assert all(isinstance(value, float) for value in stats.values())
    assert all(math.isfinite(value) for value in _without_timers(stats).values()), stats


@pytest.mark.parametrize("name", TRAINABLE)
def test_a_seed_fixes_actions_and_updates(name: str) -> None:
    (env_a, a), (env_b, b) = _setup(name), _setup(name)
    for _ in range(2):
        rollout_a, _ = collect_rollout(env_a, a)
        rollout_b, _ = collect_rollout(env_b, b)
        for x, y in zip(rollout_a, rollout_b, strict=True):
            assert torch.equal(x, y)
        assert _without_timers(a.update(rollout_a)) == _without_timers(b.update(rollout_b))
    for p, q in zip(_parameters(a), _parameters(b), strict=True):
        assert torch.equal(p, q)
    (_, fresh), (_, other) = _setup(name), _setup(name, seed=1)
    pairs = zip(_parameters(fresh), _parameters(other), strict=True)
    assert any(not torch.equal(p, q) for p, q in pairs)  # the seed sets the initial weights


@pytest.mark.parametrize("name", TRAINABLE)
def test_state_dict_round_trip_acts_and_updates_identically(name: str) -> None:
    env, original = _setup(name)
    for _ in range(2):
        original.update(collect_rollout(env, original)[0])
    buffer = io.BytesIO()
    torch.save(original.state_dict(), buffer)
    buffer.seek(0)
    _, restored = _setup(name, seed=7)  # other weights and RNG until loaded
    restored.load_state_dict(torch.load(buffer, weights_only=False))

    observation = env.reset()
    a = original.act(observation.obs, observation.state)
    b = restored.act(observation.obs, observation.state)
    assert torch.equal(a.actions, b.actions) and torch.equal(a.log_prob, b.log_prob)
    result = env.step(a.actions)
    rollout = Rollout(
        observation.obs,
        observation.state,
        a.actions,
        a.log_prob,
        result.reward,
        result.obs,
        result.state,
    )
    assert _without_timers(original.update(rollout)) == _without_timers(restored.update(rollout))
    for p, q in zip(_parameters(original), _parameters(restored), strict=True):
        assert torch.equal(p, q)
    assert torch.equal(
        original.act(observation.obs, observation.state).actions,
        restored.act(observation.obs, observation.state).actions,
    )


@pytest.mark.parametrize("name", TRAINABLE)
@pytest.mark.parametrize(
    ("field", "value"),
    [("hidden_sizes", ()), ("hidden_sizes", (64, 0)), ("actor_output_gain", 0.0)],
)
def test_bad_shared_hyperparameters_name_the_field(name: str, field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        _config(ALGORITHMS[name], **{field: value})
