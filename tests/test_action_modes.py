"""The two action modes (absolute, displacement) and the two observation frames (bs, reference)
through the env, the fixed baselines, the optimisers' decision variables and the adapters."""

from __future__ import annotations

import math

import pytest
import torch

from uavcb.algos.base import collect_rollout
from uavcb.env.actions import ActionMap
from uavcb.env.core import EnvConfig, UVAAEnv
from uavcb.env.features import EnhancedLayout
from uavcb.env.pettingzoo import parallel_env
from uavcb.env.torchrl import make_torchrl_env
from uavcb.physics.array import direction_to
from uavcb.runs import load_policy
from uavcb.scenario import Scenario

DISPLACEMENT = EnvConfig(action_mode="displacement", displacement_range_m=5.0)


def small_scenario(num_uavs: int = 4) -> Scenario:
    return Scenario(num_uavs=num_uavs)


def displacement_env(num_envs: int = 8, **changes) -> UVAAEnv:
    config = EnvConfig(action_mode="displacement", **changes)
    return UVAAEnv(small_scenario(), num_envs=num_envs, seed=3, dtype=torch.float64, config=config)


@pytest.mark.parametrize(
    ("mode", "exponent"), [("absolute", 1.0), ("displacement", 1.0), ("displacement", 3.0)]
)
def test_action_map_round_trip(mode, exponent):
    scenario = small_scenario()
    action_map = ActionMap(scenario, mode, displacement_range_m=7.5, displacement_exponent=exponent)
    env = UVAAEnv(scenario, num_envs=16, seed=0, dtype=torch.float64)
    start = env.sample_positions(16)
    actions = torch.rand(16, 4, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    targets, weights = action_map.targets(actions, start)
    low = torch.tensor(scenario.box_low, dtype=torch.float64)
    high = torch.tensor(scenario.box_high, dtype=torch.float64)
    assert bool(((targets >= low) & (targets <= high)).all())
    again, again_weights = action_map.targets(action_map.actions(targets, weights, start), start)
    torch.testing.assert_close(again, targets)
    torch.testing.assert_close(again_weights, weights)


def test_displacement_moves_at_most_the_range_and_stays_in_the_box():
    env = displacement_env(displacement_range_m=5.0)
    env.reset()
    start = env.task.start_positions
    for value in (0.0, 1.0):
        targets, _ = env.actions_to_targets(torch.full((8, 4, 4), value, dtype=torch.float64))
        move = (targets - start).abs()
        assert float(move.max()) <= 5.0 + 1e-9
        low = torch.tensor(env.scenario.box_low, dtype=torch.float64)
        high = torch.tensor(env.scenario.box_high, dtype=torch.float64)
        expected = (start + (5.0 if value else -5.0)).clamp(low, high)
        torch.testing.assert_close(targets, expected)


def test_displacement_exponent_is_fine_near_stay_and_reaches_the_range():
    scenario = small_scenario()
    cubic = ActionMap(scenario, "displacement", 50.0, 3.0)
    start = torch.zeros(1, 4, 3, dtype=torch.float64) + torch.tensor([0.0, 0.0, 110.0]).double()
    offsets = torch.tensor([0.5, 0.55, 0.8, 1.0], dtype=torch.float64)
    actions = torch.stack(
        (offsets, offsets.new_full((4,), 0.5), offsets.new_full((4,), 0.5), offsets.new_ones(4)),
        dim=-1,
    ).unsqueeze(0)
    moves = cubic.targets(actions, start)[0][0, :, 0] - start[0, :, 0]
    expected = torch.tensor([0.0, 50 * 0.1**3, 50 * 0.6**3, 50.0], dtype=torch.float64)
    torch.testing.assert_close(moves, expected)


def test_half_action_is_stay_and_costs_no_energy():
    env = displacement_env()
    env.reset()
    result = env.step(torch.full((8, 4, 4), 0.5, dtype=torch.float64))
    torch.testing.assert_close(result.info["position_m"], env.task.start_positions)
    assert float(result.info["total_energy_j"].abs().max()) == 0.0


def test_absolute_mode_is_unchanged_paper_map():
    scenario = small_scenario()
    env = UVAAEnv(scenario, num_envs=2, seed=0, dtype=torch.float64)
    env.reset()
    targets, weights = env.actions_to_targets(torch.full((2, 4, 4), 0.5, dtype=torch.float64))
    centre = (torch.tensor(scenario.box_low) + torch.tensor(scenario.box_high)) / 2
    torch.testing.assert_close(targets, centre.double().expand(2, 4, 3))
    torch.testing.assert_close(weights, torch.full((2, 4), 0.5, dtype=torch.float64))


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"action_mode": "relative"}, "action_mode must be one of"),
        ({"displacement_range_m": 0.0}, "displacement_range_m must be a finite number > 0"),
        ({"displacement_range_m": math.inf}, "displacement_range_m must be a finite number > 0"),
        ({"displacement_exponent": 0.5}, "displacement_exponent must be >= 1"),
        ({"displacement_exponent": math.nan}, "displacement_exponent must be a finite number"),
        ({"observation_frame": "uav"}, "observation_frame must be one of"),
        ({"observation": "plain", "observation_frame": "reference"}, "enhanced observation"),
    ],
)
def test_bad_action_and_frame_settings_name_the_field(changes, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**changes)


def test_mission_leg_two_moves_from_leg_one():
    env = displacement_env(num_envs=1)
    env.reset()
    first = env.step(torch.full((1, 4, 4), 1.0, dtype=torch.float64)).info["position_m"]
    env.next_leg(torch.tensor([[5000.0, 0.0, 0.0]], dtype=torch.float64))
    torch.testing.assert_close(env.task.start_positions, first)
    second = env.step(torch.full((1, 4, 4), 0.5, dtype=torch.float64))
    torch.testing.assert_close(second.info["position_m"], first)
    assert float(second.info["total_energy_j"].abs().max()) == 0.0


@pytest.mark.parametrize("name", ["stay", "laa", "raa"])
def test_fixed_baselines_fly_the_same_formation_in_both_modes(name):
    """With a range covering the box, the displacement mode reaches every slot, so LAA, RAA
    and stay fly exactly the formation they fly in the paper's absolute mode; stay is 0.5."""
    scenario = small_scenario()
    tasks = UVAAEnv(scenario, num_envs=6, seed=5, dtype=torch.float64).sample_tasks()
    formations = {}
    for config in (EnvConfig(), EnvConfig(action_mode="displacement", displacement_range_m=200)):
        policy = load_policy(name, scenario=scenario, env_config=config, dtype="float64")
        env = policy.make_env(6, seed=0)
        actions = policy(env.reset(task=tasks))
        formations[config.action_mode] = env.step(actions).info["position_m"]
        if name == "stay" and config.action_mode == "displacement":
            torch.testing.assert_close(actions[..., :3], torch.full_like(actions[..., :3], 0.5))
    torch.testing.assert_close(formations["absolute"], formations["displacement"])


def test_absolute_actions_are_the_objectives_currency_in_both_modes():
    scenario = small_scenario()
    tasks = UVAAEnv(scenario, num_envs=5, seed=2, dtype=torch.float64).sample_tasks()
    absolute = load_policy("stay", scenario=scenario, dtype="float64").absolute_actions(tasks)
    moved = load_policy("stay", scenario=scenario, env_config=DISPLACEMENT, dtype="float64")
    torch.testing.assert_close(moved.absolute_actions(tasks), absolute)
    targets, _ = ActionMap(scenario).targets(absolute)
    torch.testing.assert_close(targets, tasks.start_positions)


def test_reference_frame_angles_look_at_the_reference_point():
    scenario = small_scenario()
    env = UVAAEnv(scenario, num_envs=3, seed=1, dtype=torch.float64)
    tasks = env.sample_tasks()
    layout = EnhancedLayout(scenario.num_uavs)
    observed = {}
    for frame in ("bs", "reference"):
        framed = UVAAEnv(
            scenario, num_envs=3, dtype=torch.float64, config=EnvConfig(observation_frame=frame)
        )
        observed[frame] = framed.reset(task=tasks).obs
    reference = torch.minimum(
        torch.maximum(tasks.bs_position, torch.tensor(scenario.box_low).double()),
        torch.tensor(scenario.box_high).double(),
    )
    for frame, point in (("bs", tasks.bs_position), ("reference", reference)):
        theta, phi, _ = direction_to(tasks.start_positions, point.unsqueeze(-2))
        torch.testing.assert_close(observed[frame][..., layout.theta], theta / math.pi)
        torch.testing.assert_close(observed[frame][..., layout.phi], phi / math.pi)
    # every other feature (distances, weights, the reference point) is the same in both frames
    torch.testing.assert_close(observed["bs"][..., 2:], observed["reference"][..., 2:])


def test_reference_frame_separates_uavs_more_than_the_bs_frame():
    """The paper's reason for the reference point: seen from the BS kilometres away the UAVs'
    angles nearly coincide; seen from the box's edge they spread."""
    scenario = small_scenario(8)
    spread = {}
    for frame in ("bs", "reference"):
        env = UVAAEnv(scenario, num_envs=64, seed=4, config=EnvConfig(observation_frame=frame))
        spread[frame] = float(env.reset().obs[..., 1].std(dim=-1).mean())
    assert spread["reference"] > 5 * spread["bs"]


def test_training_rollout_in_displacement_mode_with_a_learner():
    from uavcb.runs.config import build_config, build_learner, make_env

    config = build_config(
        "hatrpo-ucb", overrides=["scenario.num_uavs=3", "env.action_mode=displacement"]
    )
    env = make_env(config, num_envs=4, seed=0)
    rollout, info = collect_rollout(env, build_learner(config, env))
    moves = (info["position_m"] - env.task.start_positions).abs()
    assert float(moves.max()) <= config.env.displacement_range_m + 1e-5
    assert rollout.actions.shape == (4, 3, 4)


def test_pettingzoo_adapter_in_displacement_mode():
    env = parallel_env(scenario=small_scenario(), config=DISPLACEMENT, seed=0)
    env.reset(seed=0)
    stay = {agent: [0.5, 0.5, 0.5, 1.0] for agent in env.agents}
    _, _, _, _, infos = env.step({a: torch.tensor(v).numpy() for a, v in stay.items()})
    assert all(info["total_energy_j"] == 0.0 for info in infos.values())


def test_torchrl_adapter_in_displacement_mode():
    env = make_torchrl_env(2, seed=0, scenario=small_scenario(), config=DISPLACEMENT)
    tensordict = env.reset()
    tensordict.set(("uav", "action"), torch.full((2, 4, 4), 0.5))
    out = env.step(tensordict)
    assert float(out.get(("next", "uav", "info", "total_energy_j")).abs().max()) == 0.0


def test_baselines_beside_a_displacement_run_keep_their_own_action_mode():
    """LAA beside a run acting in +-5 m displacements still flies its whole formation."""
    from uavcb.runs import baseline_like
    from uavcb.runs.config import build_config

    run = build_config("hatrpo-ucb-d", overrides=["scenario.num_uavs=4", "eval_tasks=6"])
    laa = baseline_like("laa", run)
    assert laa.config.env.action_mode == "absolute"
    assert laa.config.env.reward == run.env.reward
    env = laa.make_env(6, seed=run.eval_seed)
    flown = env.step(laa(env.reset())).info["position_m"]
    free = load_policy("laa", scenario=run.scenario)
    free_env = free.make_env(6, seed=run.eval_seed)
    torch.testing.assert_close(flown, free_env.step(free(free_env.reset())).info["position_m"])


def test_weight_exponent_maps_the_weight_action_and_back():
    scenario = small_scenario()
    cubic = ActionMap(scenario, weight_exponent=3.0)
    actions = torch.full((1, 4, 4), 0.5, dtype=torch.float64)
    actions[..., 3] = torch.tensor([0.0, 0.5, 0.9, 1.0], dtype=torch.float64)
    _, weights = cubic.targets(actions)
    expected = 1.0 - (1.0 - actions[..., 3]) ** 3
    torch.testing.assert_close(weights, expected)
    torch.testing.assert_close(cubic.actions(cubic.targets(actions)[0], weights), actions)
    with pytest.raises(ValueError, match="weight_exponent must be >= 1"):
        EnvConfig(weight_exponent=0.9)
