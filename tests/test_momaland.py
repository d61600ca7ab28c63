"""The MOMAland adapter: its API tests, the vector rewards and their scalarisation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from momaland.test.api_test import api_test
from momaland.utils.env import MOParallelEnv
from momaland.utils.parallel_wrappers import LinearizeReward
from pettingzoo.test import parallel_api_test

from uavcb.env import features
from uavcb.env.core import EnvConfig, UVAAEnv
from uavcb.env.features import RewardConfig
from uavcb.env.momaland import MOUVAAParallelEnv, env, parallel_env, raw_env
from uavcb.env.pettingzoo import parallel_env as scalar_parallel_env
from uavcb.scenario import Scenario

SMALL = Scenario(num_uavs=4)


def _random_actions(game, seed):
    rng = np.random.default_rng(seed)
    return {agent: rng.random(4).astype(np.float32) for agent in game.agents}


def test_factories_and_metadata():
    game = parallel_env(scenario=SMALL, seed=0)
    assert isinstance(game, MOParallelEnv)
    assert isinstance(raw_env(scenario=SMALL), MOUVAAParallelEnv)
    assert game.metadata["name"].endswith("_v0")
    assert game.reward_space("uav_0") is game.reward_space("uav_0")
    assert game.reward_space("uav_0").shape == (len(features.REWARD_VECTOR),)
    assert parallel_env(reward_vector="physical").reward_space("uav_0").shape == (2,)


@pytest.mark.parametrize("reward_vector", ["terms", "physical"])
def test_momaland_and_pettingzoo_api_tests(reward_vector):
    api_test(env(scenario=SMALL, seed=0, reward_vector=reward_vector), num_cycles=20)
    parallel_api_test(parallel_env(scenario=SMALL, seed=0, reward_vector=reward_vector), 20)


def test_linearised_terms_are_the_scalar_reward():
    """MOMAland's LinearizeReward with the env's weights gives back paper Eq. 14, also with
    non-default weights and energy scale (float64: equal to the last bit here)."""
    config = EnvConfig(reward=RewardConfig(weights=(80.0, 3.0, 45.0, 10.0, 7.0), energy_scale=2.0))
    kwargs = {"scenario": SMALL, "config": config, "dtype": torch.float64}
    vector_game = parallel_env(**kwargs)
    linear = LinearizeReward(vector_game, vector_game.linear_weights())
    scalar = scalar_parallel_env(**kwargs)
    for seed in range(5):
        linear.reset(seed=seed)
        scalar.reset(seed=seed)
        actions = _random_actions(scalar, seed)
        _, linearised, *_ = linear.step(actions)
        _, reward, *_ = scalar.step(actions)
        np.testing.assert_allclose(
            [linearised[a] for a in reward], list(reward.values()), rtol=1e-13, atol=1e-12
        )


def test_physical_vector_is_rate_and_minus_energy():
    game = parallel_env(scenario=SMALL, seed=3, reward_vector="physical")
    game.reset()
    _, rewards, _, _, infos = game.step(_random_actions(game, 3))
    for agent, reward in rewards.items():
        assert reward.dtype == np.float64
        np.testing.assert_allclose(
            reward, [infos[agent]["rate_bps"], -infos[agent]["total_energy_j"]], rtol=1e-6
        )
    assert game.reward_space("uav_0").contains(rewards["uav_0"])


def test_core_vectors_match_the_scalar_outcome():
    core = UVAAEnv(SMALL, num_envs=8, seed=0, dtype=torch.float64)
    core.reset()
    result = core.step(torch.rand(8, 4, 4, generator=torch.Generator().manual_seed(0)))
    weights = torch.tensor(core.config.reward.vector_weights, dtype=torch.float64)
    torch.testing.assert_close(result.info["reward_vector"] @ weights, result.reward)
    torch.testing.assert_close(
        result.info["objectives"],
        torch.stack((result.info["rate_bps"], result.info["total_energy_j"]), dim=-1),
    )


def test_bad_reward_vector_and_scalarising_the_physical_one():
    with pytest.raises(ValueError, match="reward_vector must be one of"):
        parallel_env(reward_vector="rate")
    with pytest.raises(ValueError, match="'terms' reward vector only"):
        parallel_env(reward_vector="physical").linear_weights()
