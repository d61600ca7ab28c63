"""PettingZoo ``ParallelEnv`` adapter ``uavcb.env.pettingzoo``: API, spaces, seeding, outcome,
the fixed info schema, rendering and TorchRL's ``PettingZooWrapper`` over it."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from gymnasium import spaces
from pettingzoo.test import parallel_api_test, render_test
from pettingzoo.test.state_test import test_parallel_env as pettingzoo_state_check
from pettingzoo.utils.conversions import parallel_to_aec

from uavcb.env import EnvConfig, Task, UVAAEnv, features, schema
from uavcb.env.pettingzoo import UVAAParallelEnv, parallel_env
from uavcb.scenario import Scenario

pytestmark = pytest.mark.filterwarnings("error")

SMALL = Scenario(num_uavs=3)


def random_episode(env: UVAAParallelEnv, seed: int | None = None):
    obs, infos = env.reset(seed=seed)
    actions = {agent: env.action_space(agent).sample() for agent in env.agents}
    return obs, infos, actions, env.step(actions)


# ---------------------------------------------------------------------- PettingZoo's own tests
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {
            "scenario": SMALL,
            "config": EnvConfig(observation="plain", global_state="ep"),
            "render_mode": "rgb_array",
            "dtype": torch.float64,
        },
    ],
    ids=["paper", "small-plain-float64"],
)
def test_pettingzoo_api_and_state_tests(kwargs, device):
    # Not parallel_seed_test: it compares infos with ==, and the NaN placeholders of the reset
    # infos never equal themselves; test_seeded_runs_repeat_over_many_episodes checks seeding.
    kwargs = {**kwargs, "device": device}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(parallel_env(seed=0, **kwargs), num_cycles=5)
        pettingzoo_state_check(parallel_env(**kwargs), seed=3)


def test_pettingzoo_render_test(monkeypatch):
    monkeypatch.setitem(UVAAParallelEnv.metadata, "render_fps", 100)  # pause 10 ms per frame
    # The only warning allowed: a headless (Agg) backend cannot show the "human" window.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", "FigureCanvasAgg is non-interactive")
        render_test(
            lambda render_mode: parallel_to_aec(
                parallel_env(scenario=SMALL, seed=0, render_mode=render_mode)
            )
        )


def test_default_is_the_paper_scenario():
    env = parallel_env()
    assert env.possible_agents == [f"uav_{i}" for i in range(16)]
    assert env.scenario == Scenario()
    assert env.metadata == {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "name": "uavcb_uvaa_v0",
        "is_parallelizable": True,
    }
    assert str(env) == "uavcb_uvaa_v0"
    assert env.agents == []
    assert env.max_num_agents == 16


def test_aec_conversion_runs():
    aec = parallel_to_aec(parallel_env(scenario=SMALL, seed=0))
    aec.reset(seed=0)
    rewards = []
    for agent in aec.agent_iter():
        _, reward, terminated, truncated, _ = aec.last()
        rewards.append(reward)
        aec.step(None if terminated or truncated else aec.action_space(agent).sample())
    assert len(rewards) == 2 * 3 and any(r != 0 for r in rewards)


# ---------------------------------------------------------------------- spaces
def test_spaces_built_once_with_the_feature_bounds():
    env = parallel_env(scenario=SMALL)
    low, high = features.observation_bounds("enhanced", 3)
    for agent in env.possible_agents:
        space = env.observation_space(agent)
        assert space is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert isinstance(space, spaces.Box) and space.dtype == np.float32
        assert space.shape == (5 + 2 * 2 + 3,)
        np.testing.assert_array_equal(space.low, low.numpy().astype(np.float32))
        np.testing.assert_array_equal(space.high, high.numpy().astype(np.float32))
        action = env.action_space(agent)
        assert action.dtype == np.float32 and action.shape == (4,)
        np.testing.assert_array_equal(action.low, np.zeros(4))
        np.testing.assert_array_equal(action.high, np.ones(4))
    # every agent has its own space objects (seeded independently)
    assert env.action_space("uav_0") is not env.action_space("uav_1")
    assert env.state_space.shape == (4 * 3 + 3,)
    state = env.global_state_space("uav_0")
    assert state is env.global_state_space("uav_0") and state.shape == (4 * 3 + 3 + 4 + 2,)


@pytest.mark.parametrize("observation", ["enhanced", "plain"])
def test_observations_and_states_stay_in_their_spaces(observation):
    env = parallel_env(config=EnvConfig(observation=observation), seed=0)
    for agent in env.possible_agents:
        env.action_space(agent).seed(100)
    for _ in range(30):
        obs, _, _, (obs_after, rewards, _, _, _) = random_episode(env)
        state_after = env.state()
        for batch in (obs, obs_after):
            for agent, value in batch.items():
                assert value.dtype == np.float32
                assert env.observation_space(agent).contains(value), (agent, value)
        assert env.state_space.contains(state_after)
        for agent in env.possible_agents:
            assert env.global_state_space(agent).contains(env.global_state(agent))
        assert all(np.isfinite(r) for r in rewards.values())


# ---------------------------------------------------------------------- seeding
def run_episodes(env: UVAAParallelEnv, episodes: int, seed: int | None):
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(42 + i)
    return [random_episode(env, seed if episode == 0 else None) for episode in range(episodes)]


def assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same(a[key], b[key])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)  # NaN equals NaN here
    else:
        assert type(a) is type(b) and (a == b or (math.isnan(a) and math.isnan(b)))


def test_seeded_runs_repeat_over_many_episodes():
    first = run_episodes(parallel_env(scenario=SMALL, seed=5), 20, seed=None)
    second = run_episodes(parallel_env(scenario=SMALL, seed=5), 20, seed=None)
    assert_same(first, second)
    # reset(seed=...) restarts the stream whatever the constructor seed and history were
    env = parallel_env(scenario=SMALL, seed=99)
    run_episodes(env, 3, seed=None)
    assert_same(
        run_episodes(env, 20, seed=7), run_episodes(parallel_env(scenario=SMALL), 20, seed=7)
    )
    # different seeds give different tasks
    other = run_episodes(parallel_env(scenario=SMALL, seed=6), 1, seed=None)
    assert not np.array_equal(first[0][0]["uav_0"], other[0][0]["uav_0"])


# ---------------------------------------------------------------------- episode contract
def info_layout(info: dict) -> dict:
    """Key -> (type, shape) of one agent's info."""
    return {key: (type(value), np.shape(value)) for key, value in info.items()}


def test_step_contract_and_infos():
    env = parallel_env(scenario=SMALL, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    obs, reset_infos = env.reset()
    assert env.agents == env.possible_agents and env.num_agents == 3
    assert set(obs) == set(reset_infos) == set(env.agents)
    actions = {agent: env.action_space(agent).sample() for agent in env.agents}
    obs, rewards, terminations, truncations, infos = env.step(actions)
    assert env.agents == []
    assert terminations == dict.fromkeys(env.possible_agents, True)
    assert truncations == dict.fromkeys(env.possible_agents, False)
    assert all(type(r) is float for r in rewards.values())

    # one fixed schema: the same keys, types and shapes for every agent, at reset and at step
    expected = {
        key: (np.ndarray, shape) if shape else (float, ())
        for key, shape in schema.INFO_SHAPES.items()
    }
    expected["global_state"] = (np.ndarray, (4 * 3 + 3 + 4 + 2,))
    for info in (*reset_infos.values(), *infos.values()):
        assert info_layout(info) == expected
    for agent in env.possible_agents:
        before, after = reset_infos[agent], infos[agent]
        for key in schema.OUTCOME_SHAPES:
            assert np.isnan(before[key]).all(), key
            assert np.isfinite(after[key]).all(), key
        for key in schema.START_SHAPES:  # the task, repeated at step
            np.testing.assert_array_equal(before[key], after[key])
        assert not np.array_equal(before["global_state"], after["global_state"])

    shared = [key for key in schema.OUTCOME_SHAPES if not key.startswith("reward/")][:8]
    for info in infos.values():
        for key in (*shared, "reward/transmission"):
            assert info[key] == infos["uav_0"][key]
    assert sum(info["energy_j"] for info in infos.values()) == pytest.approx(
        infos["uav_0"]["total_energy_j"], rel=1e-6
    )
    assert infos["uav_1"]["weight"] == pytest.approx(float(actions["uav_1"][3]))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(actions)


def test_info_schema_covers_the_core_info():
    core = UVAAEnv(SMALL, num_envs=2, seed=0)
    core.reset()
    info = core.step(torch.rand(2, 3, 4)).info
    assert set(schema.OUTCOME_SHAPES) == set(info)  # one set of names, the core's and the adapters'


@pytest.mark.parametrize("global_state", ["agent_specific", "ep", "fp"])
def test_global_state_is_the_cores(global_state):
    config = EnvConfig(global_state=global_state)
    env = parallel_env(scenario=SMALL, config=config, seed=0)
    core = UVAAEnv(SMALL, num_envs=1, config=config)
    _, infos = env.reset()
    expected = core.reset(task=env.core.task).state[0]
    for i, agent in enumerate(env.possible_agents):
        np.testing.assert_array_equal(infos[agent]["global_state"], expected[i].numpy())
        np.testing.assert_array_equal(env.global_state(agent), expected[i].numpy())
        assert env.global_state_space(agent).contains(env.global_state(agent))
    actions = torch.rand(1, 3, 4, generator=torch.Generator().manual_seed(0))
    _, _, _, _, infos = env.step({a: actions[0, i].numpy() for i, a in enumerate(env.agents)})
    expected = core.step(actions).state[0]
    for i, agent in enumerate(env.possible_agents):
        np.testing.assert_array_equal(infos[agent]["global_state"], expected[i].numpy())
        np.testing.assert_array_equal(env.global_state(agent), expected[i].numpy())
        assert env.global_state_space(agent).contains(env.global_state(agent))


def test_invalid_actions_and_arguments():
    env = parallel_env(scenario=SMALL, seed=0)
    env.reset()
    good = {agent: np.full(4, 0.5, dtype=np.float32) for agent in env.agents}
    with pytest.raises(ValueError, match="uav_2"):
        env.step({k: v for k, v in good.items() if k != "uav_2"})
    with pytest.raises(ValueError, match="uav_7"):
        env.step({**good, "uav_7": good["uav_0"]})
    with pytest.raises(ValueError, match=r"uav_1.*\(3,\)"):
        env.step({**good, "uav_1": np.zeros(3)})
    with pytest.raises(ValueError, match="NaN"):
        env.step({**good, "uav_0": np.array([0.5, np.nan, 0.5, 0.5])})
    _, _, _, _, infos = env.step({**good, "uav_0": np.array([1.5, 0.5, -1.0, 0.5])})
    assert infos["uav_0"]["clipped_fraction"] == pytest.approx(2 / 12)
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="ansi")
    with pytest.raises(ValueError, match="Task"):
        env.reset(options={"task": (1, 2, 3)})


def test_matches_the_core_env_on_an_explicit_task():
    core = UVAAEnv(SMALL, num_envs=1, seed=0)
    task = core.sample_tasks().map(lambda t: t[0])  # unbatched [N, 3], [N], [3]
    env = parallel_env(scenario=SMALL)
    obs, infos = env.reset(options={"task": task})
    expected = core.reset(task=task)
    for i, agent in enumerate(env.possible_agents):
        np.testing.assert_array_equal(obs[agent], expected.obs[0, i].numpy())
        np.testing.assert_allclose(infos[agent]["start_position_m"], task.start_positions[i])
    actions = torch.rand(1, 3, 4, generator=torch.Generator().manual_seed(0))
    obs, rewards, _, _, infos = env.step(
        {a: actions[0, i].numpy() for i, a in enumerate(env.possible_agents)}
    )
    result = core.step(actions)
    for i, agent in enumerate(env.possible_agents):
        np.testing.assert_array_equal(obs[agent], result.obs[0, i].numpy())
        assert rewards[agent] == result.reward[0, i].item()
        assert infos[agent]["energy_j"] == result.info["energy_j"][0, i].item()
        assert infos[agent]["rate_bps"] == result.info["rate_bps"][0].item()
        np.testing.assert_allclose(infos[agent]["position_m"], result.info["position_m"][0, i])
    ep = UVAAEnv(SMALL, num_envs=1, config=EnvConfig(global_state="ep"))
    expected_state = ep.observe(
        result.info["position_m"], result.info["weight"], core.task.bs_position
    ).state[0, 0]
    np.testing.assert_array_equal(env.state(), expected_state.numpy())


# ---------------------------------------------------------------------- rendering
@pytest.mark.parametrize(
    "bs", [(3000.0, -2000.0, 0.0), (10.0, 20.0, 0.0)], ids=["far", "under-the-box"]
)
def test_render_rgb_array(bs):
    env = parallel_env(scenario=Scenario(num_uavs=5), render_mode="rgb_array", seed=0)
    env.reset()
    task = env.core.task
    env.reset(options={"task": Task(task.start_positions, task.start_weights, torch.tensor(bs))})
    before = env.render()
    env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    after = env.render()
    for image in (before, after):
        assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
        assert image.shape[0] >= 200 and image.shape[1] >= 400
        assert image.std() > 10  # not blank
    assert before.shape == after.shape and not np.array_equal(before, after)


def test_render_without_mode_warns_and_returns_none():
    env = parallel_env(scenario=SMALL)
    env.reset()
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# ---------------------------------------------------------------------- TorchRL's wrapper
@pytest.mark.parametrize("use_mask", [False, True], ids=["no-mask", "mask"])
@pytest.mark.parametrize("return_state", [False, True], ids=["no-state", "state"])
def test_torchrl_pettingzoo_wrapper(return_state, use_mask):
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    with warnings.catch_warnings():  # TorchRL names the one PettingZoo version it tests with
        warnings.filterwarnings("ignore", "PettingZoo in TorchRL is tested using version")
        env = PettingZooWrapper(
            env=parallel_env(scenario=SMALL, seed=0), return_state=return_state, use_mask=use_mask
        )
    assert env.group_map == {"uav": ["uav_0", "uav_1", "uav_2"]}
    check_env_specs(env, seed=0)
    rollout = env.rollout(4, break_when_any_done=False)  # four tasks, reset after each
    assert rollout.batch_size == (4,)
    info, after = rollout["uav", "info"], rollout["next", "uav", "info"]
    assert set(info.keys()) == set(schema.INFO_SHAPES) | {"global_state"}
    assert info["rate_bps"].isnan().all() and after["rate_bps"].isfinite().all()
    assert (after["rate_bps"] > 0).all()
    assert info["global_state"].shape == (4, 3, 4 * 3 + 3 + 4 + 2)
    assert rollout["next", "done"].all() and rollout["next", "uav", "reward"].shape == (4, 3, 1)
    if return_state:
        assert rollout["state"].shape == (4, 4 * 3 + 3)
