"""The C5 safety layer: properties of the projection, and the env and deployment using it."""

from __future__ import annotations

import pytest
import torch

from uavcb.env.core import EnvConfig, Task, UVAAEnv
from uavcb.env.safety import SafetyConfig, separate, separate_actions, violated_pairs
from uavcb.physics.array import pairwise_distances
from uavcb.runs import load_policy
from uavcb.scenario import Scenario

F64 = torch.float64


def _box(scenario: Scenario) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.tensor(scenario.box_low, dtype=F64), torch.tensor(scenario.box_high, dtype=F64)


def _adversarial(n: int) -> dict[str, torch.Tensor]:
    low, high = _box(Scenario(num_uavs=n))
    generator = torch.Generator().manual_seed(n)
    return {
        "one point": ((low + high) / 2).expand(1, n, 3),
        "low corner": low.expand(1, n, 3),
        "high corner": high.expand(1, n, 3),
        # a 2 m cube at the box centre: dense but not coincident
        "dense": (low + high) / 2 + 2 * torch.rand(8, n, 3, dtype=F64, generator=generator) - 1,
    }


# 64 UAVs in one plane at a corner need more rounds than the default: sphere only at N = 64
@pytest.mark.parametrize(("n", "tie_break"), [(16, "sphere"), (16, "horizontal"), (64, "sphere")])
def test_no_violation_left_and_every_uav_in_the_box(n, tie_break):
    scenario = Scenario(num_uavs=n)
    low, high = _box(scenario)
    for name, positions in _adversarial(n).items():
        safe = separate(positions, scenario, SafetyConfig(tie_break=tie_break))
        assert violated_pairs(positions, scenario.d_min_m).min() > 0, name
        assert violated_pairs(safe, scenario.d_min_m).max() == 0, name
        assert bool(((safe >= low) & (safe <= high)).all()), name


def test_feasible_formations_come_back_unchanged():
    env = UVAAEnv(Scenario(), num_envs=32, seed=4, dtype=F64)
    positions = env.sample_positions(32)
    assert torch.equal(separate(positions, env.scenario), positions)
    again = separate(separate(_adversarial(16)["one point"], env.scenario), env.scenario)
    assert torch.equal(separate(again, env.scenario), again)  # idempotent


def test_a_small_violation_moves_the_pair_apart_by_its_deficit_only():
    scenario = Scenario(num_uavs=2)
    d = scenario.d_min_m - 0.02  # 2 cm short
    positions = torch.tensor([[[0.0, 0.0, 110.0], [d, 0.0, 110.0]]], dtype=F64)
    safe = separate(positions, scenario, SafetyConfig(margin_m=1e-3))
    moved = torch.linalg.vector_norm(safe - positions, dim=-1)
    torch.testing.assert_close(moved, torch.full((1, 2), 0.0105, dtype=F64))
    distance = pairwise_distances(safe)[0, 0, 1]
    assert float(distance) == pytest.approx(scenario.d_min_m + 1e-3, abs=1e-12)
    assert safe[0, :, 1:].eq(positions[0, :, 1:]).all()  # along the joining line only


def test_dtype_and_actions():
    scenario = Scenario(num_uavs=16)
    positions = _adversarial(16)["low corner"].float()
    safe = separate(positions, scenario)
    assert safe.dtype == torch.float32
    assert violated_pairs(safe, scenario.d_min_m).max() == 0
    actions = torch.cat((torch.zeros(1, 16, 3), torch.rand(1, 16, 1)), dim=-1).double()
    safe_actions = separate_actions(actions, scenario)
    assert torch.equal(safe_actions[..., 3], actions[..., 3])
    assert float(safe_actions.min()) >= 0 and float(safe_actions.max()) <= 1


def test_the_env_flies_the_projected_targets_and_charges_their_energy():
    scenario = Scenario(num_uavs=4)
    start = torch.tensor(
        [[-10.0, 0.0, 110.0], [10.0, 0.0, 110.0], [0.0, -10.0, 110.0], [0.0, 10.0, 110.0]],
        dtype=F64,
    )
    task = Task(start, torch.ones(4, dtype=F64), torch.tensor([3000.0, 0.0, 0.0], dtype=F64))
    actions = torch.full((1, 4, 4), 0.5, dtype=F64)  # every UAV to the same point
    plain = UVAAEnv(scenario, dtype=F64)
    plain.reset(task=task)
    penalised = plain.step(actions).info
    safe = UVAAEnv(scenario, dtype=F64, config=EnvConfig(enforce_separation=True))
    safe.reset(task=task)
    info = safe.step(actions).info
    assert penalised["violated_pairs"][0] == 6 and info["violated_pairs"][0] == 0
    assert info["violated_pairs_decided"][0] == 6
    added = info["total_energy_j"] - penalised["total_energy_j"]
    torch.testing.assert_close(info["safety_energy_j"], added)
    assert float(info["safety_displacement_m"][0]) < scenario.d_min_m
    assert penalised["safety_energy_j"][0] == 0 and penalised["violated_pairs_decided"][0] == 6


def test_stay_keeps_the_start_and_the_weights_one():
    policy = load_policy("stay", scenario=Scenario(num_uavs=5), dtype="float64")
    env = policy.make_env(3, seed=2)
    observation = env.reset()
    info = env.step(policy(observation)).info
    torch.testing.assert_close(info["position_m"], env.task.start_positions)
    assert float(info["total_energy_j"].abs().max()) < 1e-6
    assert torch.equal(info["weight"], torch.ones(3, 5, dtype=F64))


def test_only_violating_tasks_move_and_the_result_keeps_the_input_layout():
    """Each round works on the tasks that still violate; the others come back bit for bit, and
    the result has the input's memory layout (so that later sums round as they did)."""
    scenario = Scenario(num_uavs=6)
    low, high = torch.tensor(scenario.box_low), torch.tensor(scenario.box_high)
    generator = torch.Generator().manual_seed(3)
    positions = low + (high - low) * torch.rand(9, 6, 3, generator=generator)
    positions[4, 1] = positions[4, 0] + 0.5  # one task with a pair 0.87 m apart
    positions = positions.transpose(0, 1).contiguous().transpose(0, 1)  # agent-major storage
    feasible = torch.ones(9, dtype=torch.bool)
    feasible[4] = False
    assert bool((violated_pairs(positions[feasible], scenario.d_min_m) == 0).all())
    out = separate(positions, scenario)
    assert out.stride() == positions.stride()
    assert torch.equal(out[feasible], positions[feasible])
    assert int(violated_pairs(out, scenario.d_min_m)[4]) == 0
