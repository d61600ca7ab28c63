"""A per-task energy preference the agents observe (issue 22's conditioned policy)."""

from __future__ import annotations

import math

import pytest
import torch

from uavcb.env.core import EnvConfig, UVAAEnv
from uavcb.env.features import PreferenceConfig, RewardConfig
from uavcb.env.pettingzoo import parallel_env
from uavcb.runs.config import ConfigError, build_config
from uavcb.scenario import Scenario

SMALL = Scenario(num_uavs=4)
CONDITIONED = EnvConfig(
    preference=PreferenceConfig(conditioned=True, energy_scale_range=(0.25, 4.0))
)
F64 = torch.float64


def _env(config: EnvConfig, num_envs: int = 64, seed: int = 0) -> UVAAEnv:
    return UVAAEnv(SMALL, num_envs=num_envs, seed=seed, dtype=F64, config=config)


def test_conditioned_tasks_are_the_plain_ones_with_a_log_uniform_preference():
    plain, conditioned = _env(EnvConfig(), 4000), _env(CONDITIONED, 4000)
    plain.reset()
    observation = conditioned.reset()
    for name in ("start_positions", "start_weights", "bs_position"):
        torch.testing.assert_close(getattr(conditioned.task, name), getattr(plain.task, name))
    scale = conditioned.task.energy_scale
    assert scale is not None and bool(((scale >= 0.25) & (scale <= 4.0)).all())
    log4 = torch.log(scale) / math.log(4.0)  # uniform on [-1, 1]: mean 0, variance 1/3
    assert abs(float(log4.mean())) < 0.05 and abs(float(log4.var()) - 1 / 3) < 0.03
    assert conditioned.observation_dim == plain.observation_dim + 1
    assert conditioned.state_dim == plain.state_dim + 1
    torch.testing.assert_close(observation.obs[..., -1], log4[:, None].expand(-1, 4))
    torch.testing.assert_close(observation.state[..., -1], log4[:, None].expand(-1, 4))


@pytest.mark.parametrize("scale", [0.25, 1.0, 3.0])
def test_a_preference_rewards_as_the_specialist_of_that_energy_scale(scale):
    """Conditioned at s = the env whose E_ref is scaled by s: the same reward, the same
    observation but the preference entry."""
    specialist = _env(EnvConfig(reward=RewardConfig(energy_scale=scale)))
    conditioned = _env(CONDITIONED)
    tasks = specialist.sample_tasks()
    actions = torch.rand(64, 4, 4, generator=torch.Generator().manual_seed(1), dtype=F64)
    expected = specialist.reset(task=tasks)
    observed = conditioned.reset(task=tasks._replace(energy_scale=torch.tensor(scale)))
    torch.testing.assert_close(observed.obs[..., :-1], expected.obs)
    torch.testing.assert_close(
        conditioned.step(actions).reward, specialist.step(actions).reward, rtol=1e-12, atol=1e-12
    )


@pytest.mark.parametrize("scale", [0.25, 3.0])
def test_an_unconditioned_env_scales_a_tasks_reward_without_observing_it(scale):
    """A plain env's task of energy scale s (R runs of different ``reward.energy_scale`` in one
    batch) rewards as the env whose E_ref is scaled by s and observes as it."""
    specialist = _env(EnvConfig(reward=RewardConfig(energy_scale=scale)))
    plain = _env(EnvConfig())
    tasks = specialist.sample_tasks()
    actions = torch.rand(64, 4, 4, generator=torch.Generator().manual_seed(1), dtype=F64)
    expected = specialist.reset(task=tasks)
    observed = plain.reset(task=tasks._replace(energy_scale=torch.full((64,), scale, dtype=F64)))
    assert torch.equal(observed.obs, expected.obs) and torch.equal(observed.state, expected.state)
    torch.testing.assert_close(
        plain.step(actions).reward, specialist.step(actions).reward, rtol=1e-12, atol=1e-12
    )


def test_explicit_tasks_take_the_range_centre_and_keep_it_on_the_next_leg():
    fixed = EnvConfig(preference=PreferenceConfig(conditioned=True, energy_scale_range=(2.0, 2.0)))
    env = _env(fixed, num_envs=3)
    tasks = _env(EnvConfig(), num_envs=3).sample_tasks()
    observation = env.reset(task=tasks)
    assert env.task.energy_scale is not None
    torch.testing.assert_close(env.task.energy_scale, torch.full((3,), 2.0, dtype=F64))
    torch.testing.assert_close(observation.obs[..., -1], torch.full((3, 4), 0.5, dtype=F64))
    env.step(torch.full((3, 4, 4), 0.5, dtype=F64))
    env.next_leg(tasks.bs_position.flip(0))
    torch.testing.assert_close(env.task.energy_scale, torch.full((3,), 2.0, dtype=F64))


def test_pettingzoo_spaces_hold_the_preference():
    game = parallel_env(scenario=SMALL, config=CONDITIONED, seed=0)
    observations, infos = game.reset(seed=0)
    for agent in game.agents:
        assert game.observation_space(agent).contains(observations[agent])
        assert game.global_state_space(agent).contains(infos[agent]["global_state"])
    assert game.state_space.contains(game.state())
    assert game.state().shape == game.state_space.shape


def test_bad_preferences_are_refused():
    with pytest.raises(ValueError, match="needs preference.conditioned=true"):
        PreferenceConfig(energy_scale_range=(0.5, 2.0))
    with pytest.raises(ValueError, match="0 < low <= high"):
        PreferenceConfig(conditioned=True, energy_scale_range=(4.0, 0.25))
    with pytest.raises(ValueError, match="0 < low <= high"):
        PreferenceConfig(conditioned=True, energy_scale_range=(0.0, 1.0))
    tasks = _env(EnvConfig(), num_envs=2).sample_tasks()
    with pytest.raises(ValueError, match="energy_scale must be > 0"):
        _env(CONDITIONED, num_envs=2).reset(task=tasks._replace(energy_scale=-torch.ones(2)))
    with pytest.raises(ConfigError, match="energy_scale_range"):
        build_config("hatrpo-ucb", overrides=["env.preference.energy_scale_range=[1,2]"])


def test_the_registered_method_is_conditioned():
    config = build_config("hatrpo-ucb-pc")
    assert config.env.preference.conditioned
    assert tuple(config.env.preference.energy_scale_range) == (0.25, 4.0)
    assert config.env.action_mode == "displacement" and config.env.enforce_separation


def test_at_preference_tells_a_conditioned_policy_and_rescores_any_other():
    from uavcb.evaluate import at_preference, deploy, scored_energy_scale
    from uavcb.runs.config import build_learner, make_env
    from uavcb.runs.policy import DeterministicPolicy, load_policy

    config = build_config("hatrpo-ucb-pc", overrides=["scenario.num_uavs=4"])
    policy = DeterministicPolicy("pc", config, build_learner(config, make_env(config, 1, 0)))
    told = at_preference(policy, 2.0)
    assert tuple(told.config.env.preference.energy_scale_range) == (2.0, 2.0)
    assert scored_energy_scale(policy) == 1.0 and scored_energy_scale(told) == 2.0
    tasks = _env(EnvConfig(), num_envs=5).sample_tasks()
    flown = deploy(told, tasks)
    assert flown.env.task.energy_scale is not None
    torch.testing.assert_close(flown.env.task.energy_scale, torch.full((5,), 2.0))
    stay = at_preference(load_policy("stay"), 0.5)
    assert stay.config.env.reward.energy_scale == 0.5
    with pytest.raises(ValueError, match="finite number > 0"):
        at_preference(stay, 0.0)
