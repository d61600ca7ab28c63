"""Observations, global states, reference point and reward symmetry (``uavcb.env.features``)."""

from __future__ import annotations

import math

import pytest
import torch

from uavcb.env import EnvConfig, Task, UVAAEnv, features
from uavcb.env.features import EnhancedLayout, StateLayout
from uavcb.scenario import Scenario

F64 = torch.float64
SCENARIO = Scenario()


# ---------------------------------------------------------------------- reference point
def box_grid(scenario: Scenario, pitch_m: float) -> torch.Tensor:
    """``[M, 3]`` points of the flight box on a grid that contains its faces and centre lines."""
    axes = [
        torch.linspace(lo, hi, round((hi - lo) / pitch_m) + 1, dtype=F64)
        for lo, hi in zip(scenario.box_low, scenario.box_high, strict=True)
    ]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)


BS_POSITIONS = {
    "east": (5000.0, 0.0, 0.0),
    "south": (0.0, -3000.0, 0.0),
    "north-east diagonal": (3000.0, 3000.0, 0.0),
    "south-west diagonal": (-7000.0, -7000.0, 0.0),
    "off-axis": (-2000.0, 37.0, 0.0),
    "grazing": (1200.0, -45.0, 0.0),
    "under the box": (10.0, -20.0, 0.0),
    "above the box": (-5.0, 3.0, 500.0),
}


@pytest.mark.parametrize("bs", BS_POSITIONS.values(), ids=BS_POSITIONS.keys())
def test_reference_point_is_the_closest_box_point(bs):
    grid = box_grid(SCENARIO, pitch_m=1.0)  # includes x, y = -50..50 and z = 100..120 in 1 m
    bs_t = torch.tensor(bs, dtype=F64)
    reference = features.reference_point(bs_t, SCENARIO)
    distances = (grid - bs_t).norm(dim=-1)
    best = grid[distances.argmin()]
    # on the grid, rounded coordinates of every case are exact grid points
    torch.testing.assert_close(reference, best, rtol=0, atol=1e-9)
    low, high = torch.tensor(SCENARIO.box_low), torch.tensor(SCENARIO.box_high)
    assert ((reference >= low) & (reference <= high)).all()
    assert (reference - bs_t).norm() <= distances.min() + 1e-9


def test_reference_point_off_grid_by_brute_force():
    """BS whose closest point is not a grid point: the grid minimum is within half a pitch."""
    generator = torch.Generator().manual_seed(0)
    grid = box_grid(SCENARIO, pitch_m=0.5)
    for _ in range(5):
        azimuth = 2 * math.pi * torch.rand((), generator=generator, dtype=F64)
        bs = torch.stack((3000 * azimuth.cos(), 3000 * azimuth.sin(), torch.zeros((), dtype=F64)))
        reference = features.reference_point(bs, SCENARIO)
        distances = (grid - bs).norm(dim=-1)
        assert (reference - bs).norm() <= distances.min() + 1e-9
        assert (reference - grid[distances.argmin()]).norm() <= 0.5 * math.sqrt(3) / 2 + 1e-9


def test_bs_under_the_box_gives_its_footprint_at_h_min():
    bs = torch.tensor([[10.0, -20.0, 0.0], [-49.0, 49.9, 0.0]], dtype=F64)
    reference = features.reference_point(bs, SCENARIO)
    expected = torch.tensor([[10.0, -20.0, 100.0], [-49.0, 49.9, 100.0]], dtype=F64)
    assert torch.equal(reference, expected)


def test_observed_reference_and_distances():
    env = UVAAEnv(Scenario(num_uavs=4), num_envs=2, seed=0, dtype=F64)
    task = env.sample_tasks()
    bs = torch.tensor([[3000.0, 3000.0, 0.0], [10.0, -20.0, 0.0]], dtype=F64)
    observation = env.reset(task=Task(task.start_positions, task.start_weights, bs))
    layout = EnhancedLayout(4)
    expected_reference = torch.tensor([[1.0, 1.0, 0.0], [0.2, -0.4, 0.0]], dtype=F64)
    for agent in range(4):
        torch.testing.assert_close(observation.obs[:, agent, layout.reference], expected_reference)
    reference = torch.tensor([[50.0, 50.0, 100.0], [10.0, -20.0, 100.0]], dtype=F64)
    d_ir = (task.start_positions - reference.unsqueeze(1)).norm(dim=-1)
    torch.testing.assert_close(
        observation.obs[..., layout.to_reference], d_ir / SCENARIO.box_diagonal_m
    )


# ---------------------------------------------------------------------- layouts
def test_enhanced_observation_recomputed():
    n = 5
    env = UVAAEnv(Scenario(num_uavs=n), num_envs=3, seed=1, dtype=F64)
    obs = env.reset().obs
    positions, weights, bs = env.task[:3]
    layout = EnhancedLayout(n)
    diagonal = SCENARIO.box_diagonal_m
    delta = bs.unsqueeze(1) - positions
    origin = positions.mean(dim=1, keepdim=True)
    torch.testing.assert_close(
        obs[..., layout.theta], torch.acos(delta[..., 2] / delta.norm(dim=-1)) / math.pi
    )
    torch.testing.assert_close(
        obs[..., layout.phi], torch.atan2(delta[..., 1], delta[..., 0]) / math.pi
    )
    torch.testing.assert_close(
        obs[..., layout.to_origin], (positions - origin).norm(dim=-1) / diagonal
    )
    assert torch.equal(obs[..., layout.weight], weights)
    others = obs[..., layout.others].unflatten(-1, (n - 1, 2))
    for i in range(n):
        js = [j for j in range(n) if j != i]
        d_ji = (positions[:, js] - positions[:, i : i + 1]).norm(dim=-1)
        torch.testing.assert_close(others[:, i, :, 0], d_ji / diagonal)
        assert torch.equal(others[:, i, :, 1], weights[:, js])
    assert layout.size == obs.shape[-1] == 5 + 2 * (n - 1) + 3


def test_global_states_recomputed():
    n = 4
    states = {}
    for kind in ("agent_specific", "ep", "fp"):
        env = UVAAEnv(
            Scenario(num_uavs=n), num_envs=2, seed=2, dtype=F64, config=EnvConfig(global_state=kind)
        )
        observation = env.reset()
        states[kind] = observation.state
    obs, (positions, weights, bs) = observation.obs, env.task[:3]
    layout = StateLayout(n)
    normalised = torch.stack(
        (positions[..., 0] / 50, positions[..., 1] / 50, (positions[..., 2] - 100) / 20, weights),
        dim=-1,
    )
    reference = features.reference_point(bs, SCENARIO)
    normalised_reference = torch.stack(
        (reference[:, 0] / 50, reference[:, 1] / 50, (reference[:, 2] - 100) / 20), dim=-1
    )
    ep = torch.cat((normalised.flatten(1), normalised_reference), dim=-1)
    for agent in range(n):
        torch.testing.assert_close(states["ep"][:, agent], ep)
        torch.testing.assert_close(states["fp"][:, agent], obs.flatten(1))
        specific = states["agent_specific"][:, agent]
        torch.testing.assert_close(specific[:, : layout.environment_size], ep)
        torch.testing.assert_close(specific[:, layout.own], obs[:, agent, :4])
        torch.testing.assert_close(specific[:, layout.others], obs[:, agent, 5:-3:2])
    assert layout.agent_specific_size == 5 * n + 6 and layout.environment_size == 4 * n + 3


def test_plain_observation_layout():
    n = 3
    env = UVAAEnv(
        Scenario(num_uavs=n), num_envs=2, seed=3, dtype=F64, config=EnvConfig(observation="plain")
    )
    obs = env.reset().obs
    positions, weights, bs = env.task[:3]
    own = torch.stack(
        (positions[..., 0] / 50, positions[..., 1] / 50, (positions[..., 2] - 100) / 20, weights),
        dim=-1,
    )
    for i in range(n):
        js = [j for j in range(n) if j != i]
        torch.testing.assert_close(obs[:, i, :4], own[:, i])
        torch.testing.assert_close(obs[:, i, 4 : 4 * n], own[:, js].flatten(1))
        torch.testing.assert_close(obs[:, i, 4 * n :], bs / 10000.0)


# ---------------------------------------------------------------------- bounds
@pytest.mark.parametrize("observation", ["enhanced", "plain"])
@pytest.mark.parametrize("num_uavs", [4, 16])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_observations_within_bounds(observation, num_uavs, dtype):
    b = 64
    env = UVAAEnv(
        Scenario(num_uavs=num_uavs),
        num_envs=b,
        seed=4,
        dtype=dtype,
        config=EnvConfig(observation=observation),
    )
    low, high = (bound.to(dtype) for bound in features.observation_bounds(observation, num_uavs))
    generator = torch.Generator().manual_seed(5)
    corners = torch.randint(0, 2, (b, num_uavs, 4), generator=generator).to(dtype)
    observations = []
    for round_ in range(4):
        observations.append(env.reset().obs)
        actions = (
            corners if round_ == 0 else torch.rand(b, num_uavs, 4, generator=generator, dtype=dtype)
        )
        observations.append(env.step(actions).obs)
    # every UAV in one corner; BS under the box, or (enhanced: any BS) above the far corner,
    # which puts the reference point a whole box diagonal away
    start = torch.tensor(SCENARIO.box_low, dtype=dtype).expand(num_uavs, 3)
    extremes = [(40.0, 45.0, 0.0)] + ([(60.0, 60.0, 130.0)] if observation == "enhanced" else [])
    for bs in extremes:
        task = Task(start, torch.ones(num_uavs), torch.tensor(bs, dtype=dtype))
        observations.append(env.reset(task=task).obs)
        observations.append(env.step(corners).obs)
    for obs in observations:
        assert obs.shape[-1] == low.shape[0]
        assert torch.isfinite(obs).all()
        assert (obs >= low).all() and (obs <= high).all()


@pytest.mark.parametrize("observation", ["enhanced", "plain"])
def test_float32_observations_within_bounds_for_unrounded_box(observation):
    """A box whose sizes are not float32 numbers: corners flown to must still be in bounds."""
    scenario = Scenario(num_uavs=4, area_length_m=100.3, h_min_m=100.1, h_max_m=100.4)
    env = UVAAEnv(scenario, num_envs=16, seed=0, config=EnvConfig(observation=observation))
    low, high = (bound.float() for bound in features.observation_bounds(observation, 4))
    env.reset()
    corners = torch.randint(0, 2, (16, 4, 4), generator=torch.Generator().manual_seed(0))
    result = env.step(corners.float())
    state = features.global_state(
        "ep",
        result.obs,
        result.info["position_m"],
        result.info["weight"],
        features.geometry(result.info["position_m"], env.task.bs_position, scenario),
        scenario,
    )
    assert (result.obs >= low).all() and (result.obs <= high).all()
    assert state.abs().max() <= 1.0


# ---------------------------------------------------------------------- agent order
@pytest.mark.parametrize("observation", ["enhanced", "plain"])
def test_permuting_uavs_permutes_observations_and_rewards(observation):
    n, b = 6, 4
    env = UVAAEnv(
        Scenario(num_uavs=n),
        num_envs=b,
        seed=6,
        dtype=F64,
        config=EnvConfig(observation=observation),
    )
    task = env.sample_tasks()
    actions = torch.rand(b, n, 4, generator=torch.Generator().manual_seed(7), dtype=F64)
    actions[1, 2] = actions[1, 4]  # a violated pair, penalised for both agents
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    permuted_task = Task(
        task.start_positions[:, perm], task.start_weights[:, perm], task.bs_position
    )

    first = env.reset(task=task).obs
    result = env.step(actions)
    first_p = env.reset(task=permuted_task).obs
    result_p = env.step(actions[:, perm])

    torch.testing.assert_close(result_p.reward, result.reward[:, perm])
    assert result.info["violated_pairs"][1] == 1
    for key in ("rate_bps", "gain", "total_energy_j", "min_distance_m", "violated_pairs"):
        torch.testing.assert_close(result_p.info[key], result.info[key], msg=key)
    torch.testing.assert_close(result_p.info["energy_j"], result.info["energy_j"][:, perm])
    own = slice(0, 5) if observation == "enhanced" else slice(0, 4)
    for obs, obs_p in ((first, first_p), (result.obs, result_p.obs)):
        torch.testing.assert_close(obs_p[..., own], obs[:, perm][..., own])
        torch.testing.assert_close(obs_p[..., -3:], obs[:, perm][..., -3:])
        # the 'others' block lists the other UAVs in index order: compare it as a set
        width = 2 if observation == "enhanced" else 4
        others = obs[:, perm][..., own.stop : -3].unflatten(-1, (n - 1, width))
        others_p = obs_p[..., own.stop : -3].unflatten(-1, (n - 1, width))
        torch.testing.assert_close(_sorted_rows(others_p), _sorted_rows(others))


def _sorted_rows(rows: torch.Tensor) -> torch.Tensor:
    """``[..., K, W]`` -> the K rows in lexicographic order (as a set)."""
    keys = rows[..., 0] * 1e6 + rows[..., 1]
    order = keys.argsort(dim=-1)
    return torch.gather(rows, -2, order.unsqueeze(-1).expand_as(rows))


def test_state_layout_is_contiguous_and_named():
    layout = StateLayout(7)
    assert (layout.uavs.stop, layout.reference.stop, layout.own.stop, layout.others.stop) == (
        28,
        31,
        35,
        41,
    )
    enhanced = EnhancedLayout(7)
    assert (enhanced.others, enhanced.reference) == (slice(5, 17), slice(17, 20))
    assert features.observation_dim("plain", 7) == 31
    assert features.state_dim("fp", "plain", 7) == 7 * 31
