"""Native TorchRL env ``uavcb.env.torchrl``: specs, the core's numbers, seeding, resets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from uavcb.env import EnvConfig, UVAAEnv, schema  # noqa: E402
from uavcb.env.torchrl import make_torchrl_env  # noqa: E402
from uavcb.scenario import Scenario  # noqa: E402

SMALL = Scenario(num_uavs=3)
B, N = 5, 3


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"config": EnvConfig(observation="plain", global_state="ep"), "dtype": torch.float64},
        {"config": EnvConfig(global_state="fp"), "terminal_observation": True},
    ],
    ids=["default", "plain-ep-float64", "fp-terminal"],
)
def test_check_env_specs(kwargs, device):
    env = make_torchrl_env(B, seed=0, device=device, scenario=SMALL, **kwargs)
    check_env_specs(env, seed=1)
    assert env.device == device and env.batch_size == (B,) and env.batch_locked
    rollout = env.rollout(3, break_when_any_done=False)
    assert rollout.batch_size == (B, 3) and rollout.device == device
    dtype = kwargs.get("dtype", torch.float32)
    assert rollout["uav", "observation"].dtype == dtype
    assert rollout["next", "uav", "reward"].dtype == dtype


def test_keys_shapes_and_bounds():
    config = EnvConfig()
    env = make_torchrl_env(B, seed=0, scenario=SMALL, config=config)
    assert env.group_map == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert env.num_envs == B and env.num_agents == N
    assert env.action_key == ("uav", "action") and env.reward_key == ("uav", "reward")
    assert env.done_keys == ["done", "terminated", "truncated"]
    obs_size = 5 + 2 * (N - 1) + 3
    state_size = 4 * N + 3 + 4 + (N - 1)
    spec = env.full_observation_spec["uav"]
    assert spec["observation"].shape == (B, N, obs_size)
    assert spec["global_state"].shape == (B, N, state_size)
    for key, box in (
        ("observation", schema.observation_box(config, N)),
        ("global_state", schema.state_box(config, N)),
    ):
        np.testing.assert_array_equal(spec[key].space.low[0, 0].numpy(), box.low)
        np.testing.assert_array_equal(spec[key].space.high[0, 0].numpy(), box.high)
    action = env.full_action_spec["uav", "action"]
    assert action.shape == (B, N, 4)
    assert (action.space.low == 0).all() and (action.space.high == 1).all()
    assert env.full_reward_spec["uav", "reward"].shape == (B, N, 1)
    assert env.full_done_spec["done"].shape == (B, 1)
    info = spec["info"]
    assert set(info.keys()) == set(schema.INFO_SHAPES)
    for key, shape in schema.INFO_SHAPES.items():
        assert info[key].shape == (B, N, *shape)


def test_matches_the_core_env():
    env = make_torchrl_env(B, seed=3, scenario=SMALL, terminal_observation=True)
    core = UVAAEnv(SMALL, num_envs=B, seed=3)
    td = env.reset()
    expected = core.reset()
    torch.testing.assert_close(td["uav", "observation"], expected.obs, rtol=0, atol=0)
    torch.testing.assert_close(td["uav", "global_state"], expected.state, rtol=0, atol=0)
    info = td["uav", "info"]
    assert all(info[key].isnan().all() for key in schema.OUTCOME_SHAPES)
    torch.testing.assert_close(info["start_position_m"], core.task.start_positions)
    assert not td["done"].any()

    actions = torch.rand(B, N, 4, generator=torch.Generator().manual_seed(0))
    td.set(("uav", "action"), actions)
    out = env.step(td)["next"]
    result = core.step(actions)
    torch.testing.assert_close(out["uav", "reward"], result.reward.unsqueeze(-1), rtol=0, atol=0)
    torch.testing.assert_close(out["uav", "observation"], result.obs, rtol=0, atol=0)
    torch.testing.assert_close(out["uav", "global_state"], result.state, rtol=0, atol=0)
    info = out["uav", "info"]
    for key in ("rate_bps", "gain", "total_energy_j"):
        torch.testing.assert_close(info[key], result.info[key].unsqueeze(1).expand(B, N))
    torch.testing.assert_close(info["energy_j"], result.info["energy_j"])
    torch.testing.assert_close(info["position_m"], result.info["position_m"])
    torch.testing.assert_close(info["reward_vector"], result.info["reward_vector"])
    objectives = result.info["objectives"].unsqueeze(1).expand(B, N, 2)
    torch.testing.assert_close(info["objectives"], objectives)
    torch.testing.assert_close(info["start_position_m"], core.task.start_positions)
    assert out["done"].all() and out["terminated"].all() and not out["truncated"].any()
    assert out["done"].shape == (B, 1)


def test_terminal_observation_is_zero_by_default():
    env = make_torchrl_env(B, seed=0, scenario=SMALL)
    rollout = env.rollout(2, break_when_any_done=False)
    assert (rollout["next", "uav", "observation"] == 0).all()
    assert (rollout["next", "uav", "global_state"] == 0).all()
    assert rollout["next", "uav", "info", "rate_bps"].isfinite().all()
    # the next root observation is the reset's: a fresh task
    assert not torch.equal(rollout["uav", "observation"][:, 0], rollout["uav", "observation"][:, 1])


def same(a, b) -> bool:
    """Equal keys and leaves (NaN equal to NaN: the reset infos)."""
    keys = set(a.keys(True, True))
    return keys == set(b.keys(True, True)) and all(
        torch.equal(a[key], b[key]) or torch.allclose(a[key], b[key], 0, 0, equal_nan=True)
        for key in keys
    )


def test_seeding_repeats():
    def rollout(env):
        torch.manual_seed(0)  # the random policy draws from torch's global generator
        return env.rollout(3, break_when_any_done=False)

    first = rollout(make_torchrl_env(B, seed=7, scenario=SMALL))
    assert same(first, rollout(make_torchrl_env(B, seed=7, scenario=SMALL)))
    other = make_torchrl_env(B, seed=8, scenario=SMALL)
    assert not same(first, rollout(other))
    other.set_seed(7)
    assert same(first, rollout(other))


def test_partial_reset_is_refused():
    env = make_torchrl_env(B, seed=0, scenario=SMALL)
    td = env.reset()
    td.set("_reset", torch.tensor([[True], [False], [True], [True], [True]]))
    with pytest.raises(ValueError, match="cannot reset only some tasks"):
        env.reset(td)
    td.set("_reset", torch.ones(B, 1, dtype=torch.bool))
    assert env.reset(td)["uav", "observation"].shape == (B, N, 5 + 2 * (N - 1) + 3)


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        make_torchrl_env(0)
    with pytest.raises(ValueError, match="observation"):
        make_torchrl_env(2, config=EnvConfig(observation="pixels"))


def test_collector_runs():
    env = make_torchrl_env(B, seed=0, scenario=SMALL)
    import torchrl.collectors

    # torchrl >= 0.12 renamed SyncDataCollector to Collector
    collect = getattr(torchrl.collectors, "Collector", None) or torchrl.collectors.SyncDataCollector
    collector = collect(env, None, frames_per_batch=2 * B, total_frames=4 * B)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2 and batches[0].batch_size == (B, 2)
    assert batches[-1]["next", "uav", "reward"].isfinite().all()
