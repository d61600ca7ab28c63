"""The batched UVAA Markov game ``uavcb.env.core.UVAAEnv``: contract, physics and rewards."""

from __future__ import annotations

import math

import pytest
import torch

from uavcb.env import EnvConfig, RewardConfig, Task, UVAAEnv
from uavcb.physics import (
    GRAVITY,
    array_gain,
    flight_energy,
    max_endurance_speed,
    pairwise_distances,
    propulsion_power,
    transmission_rate,
)
from uavcb.scenario import Scenario

F64 = torch.float64

INFO_SHAPES = {  # key -> shape as a function of (B, N)
    "rate_bps": lambda b, n: (b,),
    "gain": lambda b, n: (b,),
    "energy_j": lambda b, n: (b, n),
    "total_energy_j": lambda b, n: (b,),
    "flight_time_s": lambda b, n: (b, n),
    "bs_distance_m": lambda b, n: (b,),
    "elevation_deg": lambda b, n: (b,),
    "min_distance_m": lambda b, n: (b,),
    "violated_pairs": lambda b, n: (b,),
    "violated_pairs_decided": lambda b, n: (b,),
    "safety_energy_j": lambda b, n: (b,),
    "safety_displacement_m": lambda b, n: (b,),
    "position_m": lambda b, n: (b, n, 3),
    "weight": lambda b, n: (b, n),
    "clipped_fraction": lambda b, n: (b,),
    "reward/transmission": lambda b, n: (b,),
    "reward/height": lambda b, n: (b, n),
    "reward/energy": lambda b, n: (b, n),
    "reward/to_bs": lambda b, n: (b, n),
    "reward/cohesion": lambda b, n: (b, n),
    "reward/violations": lambda b, n: (b, n),
    "reward_vector": lambda b, n: (b, n, 6),
    "objectives": lambda b, n: (b, 2),
}


def make_env(
    num_uavs: int = 4,
    num_envs: int = 3,
    dtype: torch.dtype = F64,
    seed: int = 0,
    config: EnvConfig | None = None,
    device: torch.device | str = "cpu",
    **scenario: object,
) -> UVAAEnv:
    return UVAAEnv(
        Scenario(num_uavs=num_uavs, **scenario),
        num_envs=num_envs,
        device=device,
        seed=seed,
        dtype=dtype,
        config=config,
    )


def random_actions(env: UVAAEnv, seed: int = 1) -> torch.Tensor:
    generator = torch.Generator(device=env.device).manual_seed(seed)
    return torch.rand(
        env.num_envs, env.num_agents, 4, generator=generator, dtype=env.dtype, device=env.device
    )


def actions_for(env: UVAAEnv, positions: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The actions that map to ``positions [B, N, 3]`` and ``weights [B, N]`` (inverse map)."""
    low = torch.tensor(env.scenario.box_low, dtype=positions.dtype, device=positions.device)
    high = torch.tensor(env.scenario.box_high, dtype=positions.dtype, device=positions.device)
    return torch.cat(((positions - low) / (high - low), weights.unsqueeze(-1)), dim=-1)


# ---------------------------------------------------------------------- shapes and dtypes
@pytest.mark.parametrize("num_uavs", [2, 4, 16])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize(
    ("observation", "global_state"),
    [("enhanced", "agent_specific"), ("enhanced", "ep"), ("enhanced", "fp"), ("plain", "fp")],
)
def test_shapes_and_dtypes(num_uavs, dtype, observation, global_state, device):
    b, n = 3, num_uavs
    config = EnvConfig(observation=observation, global_state=global_state)
    env = make_env(n, b, dtype, config=config, device=device)
    obs_dim = 5 + 2 * (n - 1) + 3 if observation == "enhanced" else 4 * n + 3
    state_dim = {"agent_specific": 5 * n + 6, "ep": 4 * n + 3, "fp": n * obs_dim}[global_state]
    assert (env.observation_dim, env.state_dim) == (obs_dim, state_dim)

    first = env.reset()
    result = env.step(random_actions(env))
    for obs, state in ((first.obs, first.state), (result.obs, result.state)):
        assert obs.shape == (b, n, obs_dim) and obs.dtype == dtype
        assert state.shape == (b, n, state_dim) and state.dtype == dtype
        assert obs.device.type == state.device.type == device.type
    assert result.reward.shape == (b, n) and result.reward.dtype == dtype
    assert result.done.shape == (b,) and result.done.dtype == torch.bool and result.done.all()
    assert set(result.info) == set(INFO_SHAPES)
    for key, shape in INFO_SHAPES.items():
        assert result.info[key].shape == shape(b, n), key
        assert result.info[key].dtype == dtype, key


def test_invalid_constructor_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        UVAAEnv(num_envs=0)
    with pytest.raises(ValueError, match="dtype"):
        UVAAEnv(dtype=torch.int64)
    with pytest.raises(ValueError, match="observation"):
        EnvConfig(observation="polar")


@pytest.mark.parametrize("name", ["energy_scale", "to_bs_scale", "cohesion_scale"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan])
def test_reward_scales_must_be_positive_and_finite(name, value):
    with pytest.raises(ValueError, match=name):
        RewardConfig(**{name: value})


# ---------------------------------------------------------------------- determinism
def test_same_seed_same_tasks_and_outcomes(device):
    runs = []
    for _ in range(2):
        env = make_env(5, 4, torch.float32, seed=11, device=device)
        episodes = []
        for episode in range(3):
            observation = env.reset()
            result = env.step(random_actions(env, seed=episode))
            episodes.append(
                (*env.task[:3], observation.obs, observation.state, result.reward, result.obs)
            )
        runs.append(episodes)
    for first, second in zip(*runs, strict=True):
        for a, b in zip(first, second, strict=True):
            assert torch.equal(a, b)
    # consecutive episodes are new tasks
    assert not torch.equal(runs[0][0][0], runs[0][1][0])

    other = make_env(5, 4, torch.float32, seed=12, device=device)
    other.reset()
    assert not torch.equal(other.task.start_positions, runs[0][0][0])
    assert not torch.equal(other.task.bs_position, runs[0][0][2])


def test_reset_seed_restarts_the_stream():
    env = make_env(4, 2, seed=0)
    env.reset(seed=5)
    tasks = [env.task]
    env.reset()
    tasks.append(env.task)
    env.reset()  # something else in between
    env.reset(seed=5)
    assert env.task.energy_scale is None  # an unconditioned env's tasks have no preference
    assert all(torch.equal(a, b) for a, b in zip(env.task[:3], tasks[0][:3], strict=True))
    env.reset()
    assert all(torch.equal(a, b) for a, b in zip(env.task[:3], tasks[1][:3], strict=True))


# ---------------------------------------------------------------------- rewards vs physics
def independent_outcome(
    scenario: Scenario, task: Task, actions: torch.Tensor, reward: RewardConfig
) -> dict[str, torch.Tensor]:
    """Rate, gain, energies and rewards from the physics functions and the DESIGN formulas."""
    n = scenario.num_uavs
    low = torch.tensor(scenario.box_low, dtype=F64)
    high = torch.tensor(scenario.box_high, dtype=F64)
    a = actions.clamp(0, 1)
    positions, weights = low + (high - low) * a[..., :3], a[..., 3]
    origin = positions.mean(dim=1)
    delta = task.bs_position - origin
    distance = delta.norm(dim=-1)
    theta = torch.acos(delta[:, 2] / distance)
    phi = torch.atan2(delta[:, 1], delta[:, 0])
    ch = scenario.channel
    gain = array_gain(positions, weights, theta, phi, ch.wavelength, ch.efficiency)
    elevation = torch.rad2deg(torch.asin(-delta[:, 2] / distance))
    rate = transmission_rate(
        distance,
        elevation,
        gain * n * ch.tx_power_per_uav_w,
        bandwidth=ch.bandwidth_hz,
        carrier_frequency=ch.carrier_frequency_hz,
        noise_psd_dbm_hz=ch.noise_psd_dbm_hz,
        path_loss_exponent=ch.path_loss_exponent,
        mu_los_db=ch.mu_los_db,
        mu_nlos_db=ch.mu_nlos_db,
        C=ch.los_C,
        D=ch.los_D,
    )
    # Eq. 9 with every leg at the max-endurance speed; heuristic climb P(v) + m g v (Eq. 8).
    rotor = scenario.uav.rotor.as_kwargs()
    v = max_endurance_speed(**rotor)
    per_metre_h = float(propulsion_power(v, **rotor)) / v
    per_metre_up = (float(propulsion_power(v, **rotor)) + scenario.uav.mass_kg * GRAVITY * v) / v
    move = positions - task.start_positions
    energy = (
        per_metre_h * move[..., :2].norm(dim=-1)
        + per_metre_up * move[..., 2].clamp(min=0)
        + per_metre_h * (-move[..., 2]).clamp(min=0)
    )
    e_ref = reward.energy_scale * (
        per_metre_h * math.sqrt(2) * scenario.area_length_m
        + per_metre_up * (scenario.h_max_m - scenario.h_min_m)
    )
    diagonal = math.sqrt(2 * scenario.area_length_m**2 + (scenario.h_max_m - scenario.h_min_m) ** 2)
    reference = torch.maximum(torch.minimum(task.bs_position, high), low)
    pair = (positions.unsqueeze(2) - positions.unsqueeze(1)).norm(dim=-1)
    to_origin = (positions - origin.unsqueeze(1)).norm(dim=-1)
    violations = ((pair < scenario.d_min_m).sum(dim=-1) - 1).to(F64)  # minus the diagonal
    terms = {
        "transmission": gain / n,
        "height": positions[..., 2] / scenario.h_max_m,
        "energy": -energy / e_ref,
        "to_bs": -(positions - reference.unsqueeze(1)).norm(dim=-1)
        / (reward.to_bs_scale * diagonal),
        "cohesion": -(pair.sum(dim=-1) + to_origin) / (reward.cohesion_scale * n * diagonal),
        "violations": violations,
    }
    w = reward.weights
    total = (
        w[0] * terms["transmission"].unsqueeze(-1)
        + w[1] * terms["height"]
        + w[2] * terms["energy"]
        + w[3] * terms["to_bs"]
        + w[4] * terms["cohesion"]
        - reward.violation_penalty * violations
    )
    return {
        "rate_bps": rate,
        "gain": gain,
        "energy_j": energy,
        "total": total,
        "bs_distance_m": distance,
        "elevation_deg": elevation,
        "violated_pairs": violations.sum(dim=-1) / 2,
        "energy_norm_j": e_ref,
        **{f"reward/{name}": value for name, value in terms.items()},
    }


@pytest.mark.parametrize(
    "reward",
    [
        RewardConfig(),
        RewardConfig(weights=(1.0, 2.0, 3.0, 4.0, 5.0), violation_penalty=2.5),
        RewardConfig(energy_scale=4.0, to_bs_scale=0.25, cohesion_scale=2.0),
    ],
)
def test_rewards_match_independent_physics(reward):
    env = make_env(6, 5, config=EnvConfig(reward=reward), seed=3)
    env.reset()
    actions = random_actions(env, seed=4)
    actions[0, 1] = actions[0, 0]  # a violated pair in task 0
    actions[1, :3] = actions[1, 5]  # UAVs 0, 1, 2, 5 stacked in task 1: 6 pairs
    actions[2, 0, :2] = torch.tensor([-0.3, 1.4])  # clipped
    result = env.step(actions)
    expected = independent_outcome(env.scenario, env.task, actions, reward)

    assert torch.equal(result.info["violated_pairs"][:2], torch.tensor([1.0, 6.0], dtype=F64))
    for key in (
        "rate_bps",
        "gain",
        "energy_j",
        "bs_distance_m",
        "elevation_deg",
        "violated_pairs",
        *(k for k in expected if k.startswith("reward/")),
    ):
        torch.testing.assert_close(result.info[key], expected[key], rtol=1e-9, atol=1e-9, msg=key)
    torch.testing.assert_close(result.reward, expected["total"], rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(result.info["total_energy_j"], expected["energy_j"].sum(dim=-1))
    pair = pairwise_distances(result.info["position_m"])
    off = ~torch.eye(6, dtype=torch.bool)
    torch.testing.assert_close(result.info["min_distance_m"], pair[:, off].min(dim=-1).values)
    # E_ref: flying the box's horizontal diagonal and climbing H_max - H_min
    assert env.reward_norms.energy_j == pytest.approx(expected["energy_norm_j"], rel=1e-12)


def test_runs_of_one_batch_are_scored_with_their_own_rewards():
    """``set_run_rewards``: each run's tasks score what an env of the run's own reward (scales,
    weights, penalty) gives them, bit for bit; a float where the runs agree (a run alone's
    arithmetic)."""
    scenario = Scenario(num_uavs=5, d_min_m=40.0)  # some violations to weigh
    scales = [
        RewardConfig(energy_scale=1.0, to_bs_scale=0.25, cohesion_scale=3.0),
        RewardConfig(
            energy_scale=0.3,
            to_bs_scale=0.25,
            weights=(50.0, 4.0, 60.0, 12.0, 2.5),
            violation_penalty=3.0,
        ),
    ]
    batch = UVAAEnv(scenario, num_envs=6, seed=1, dtype=F64)
    batch.set_run_rewards(scales)
    assert isinstance(batch.reward_norms.to_bs_m, float)  # the runs share it
    assert isinstance(batch.reward_weights.height, float)
    assert batch.reward_norms.energy_j.shape == batch.reward_weights.transmission.shape == (6, 1)
    tasks = batch.sample_tasks()
    actions = torch.rand(6, 5, 4, generator=torch.Generator().manual_seed(2), dtype=F64)
    batch.reset(task=tasks)
    together = batch.step(actions).reward
    for run, reward in enumerate(scales):
        alone = UVAAEnv(scenario, num_envs=3, dtype=F64, config=EnvConfig(reward=reward))
        rows = slice(3 * run, 3 * run + 3)
        alone.reset(task=tasks.map(lambda tensor, rows=rows: tensor[rows]))
        assert torch.equal(together[rows], alone.step(actions[rows]).reward)
    with pytest.raises(ValueError, match="4 runs cannot share 6 tasks"):
        batch.set_run_rewards(scales * 2)


def test_flight_time_follows_the_flight_rule():
    env = make_env(4, 3, seed=2)
    env.reset()
    result = env.step(random_actions(env))
    v = env.scenario.uav.max_endurance_speed
    move = result.info["position_m"] - env.task.start_positions
    expected = (move[..., :2].norm(dim=-1) + move[..., 2].abs()) / v
    torch.testing.assert_close(result.info["flight_time_s"], expected, rtol=1e-9, atol=1e-9)


def test_flying_to_where_you_are_costs_nothing():
    env = make_env(8, 6, seed=5)
    env.reset()
    stay = actions_for(env, env.task.start_positions, env.task.start_weights)
    result = env.step(stay)
    torch.testing.assert_close(result.info["position_m"], env.task.start_positions)
    assert result.info["energy_j"].abs().max() < 1e-9
    assert result.info["flight_time_s"].abs().max() < 1e-12
    assert torch.equal(result.info["reward/energy"].abs(), torch.zeros(6, 8, dtype=F64))
    # the same formation from the mirror-image start costs a strictly positive energy
    env.reset(
        task=Task(env.task.start_positions.flip(1), env.task.start_weights, env.task.bs_position)
    )
    assert (env.step(stay).info["total_energy_j"] > 1.0).all()


# ---------------------------------------------------------------------- resets
@pytest.mark.parametrize(
    "scenario",
    [
        {"num_uavs": 16},
        {"num_uavs": 16, "area_length_m": 5.0, "h_min_m": 100.0, "h_max_m": 101.0, "d_min_m": 0.5},
        {"num_uavs": 12, "area_length_m": 2.0, "h_min_m": 100.0, "h_max_m": 100.5, "d_min_m": 0.5},
    ],
    ids=["paper", "crowded", "very-crowded"],
)
def test_reset_never_violates_d_min(scenario):
    env = UVAAEnv(Scenario(**scenario), num_envs=128, seed=0)
    low = torch.tensor(env.scenario.box_low)
    high = torch.tensor(env.scenario.box_high)
    off = ~torch.eye(env.num_agents, dtype=torch.bool)
    for _ in range(5):
        env.reset()
        start = env.task.start_positions
        assert pairwise_distances(start)[:, off].min() >= env.scenario.d_min_m
        assert ((start >= low) & (start <= high)).all()


def test_sampled_bs_in_the_training_range():
    env = make_env(4, 512, seed=1)
    env.reset()
    bs = env.task.bs_position
    horizontal = bs[:, :2].norm(dim=-1)
    assert horizontal.min() >= 1000.0 and horizontal.max() <= 10000.0
    assert torch.equal(bs[:, 2], torch.zeros(512, dtype=F64))
    azimuth = torch.atan2(bs[:, 1], bs[:, 0])
    assert (azimuth < -2.5).any() and (azimuth > 2.5).any()  # all around
    weights = env.task.start_weights
    assert weights.min() >= 0 and weights.max() <= 1 and weights.std() > 0.2
    ones = make_env(4, 8, config=EnvConfig(initial_weights="ones"))
    ones.reset()
    assert torch.equal(ones.task.start_weights, torch.ones(8, 4, dtype=F64))


def test_explicit_task_broadcasts_and_validates():
    env = make_env(4, 3)
    start = torch.tensor(
        [[0.0, 0.0, 100.0], [1.0, 0.0, 100.0], [0.0, 1.0, 110.0], [5.0, 5.0, 120.0]], dtype=F64
    )
    task = Task(
        start,
        torch.tensor([1.0, 0.5, 0.2, 0.0], dtype=F64),
        torch.tensor([3000.0, 0.0, 0.0], dtype=F64),
    )
    observation = env.reset(task=task)
    assert env.task.start_positions.shape == (3, 4, 3)
    assert env.task.start_weights.shape == (3, 4) and env.task.bs_position.shape == (3, 3)
    for b in range(3):
        assert torch.equal(env.task.start_positions[b], start)
        assert torch.equal(observation.obs[b], observation.obs[0])
    bad = {
        "start_positions": Task(start[:3], task.start_weights, task.bs_position),
        "start_weights": Task(start, torch.ones(3, 5, dtype=F64), task.bs_position),
        "bs_position": Task(start, task.start_weights, torch.zeros(2, dtype=F64)),
    }
    for name, wrong in bad.items():
        with pytest.raises(ValueError, match=name):
            env.reset(task=wrong)
    with pytest.raises(ValueError, match="finite"):
        env.reset(task=Task(start, task.start_weights, torch.tensor([math.nan, 0.0, 0.0])))


def test_explicit_task_outside_the_box_is_rejected():
    env = make_env(2, 1)
    bs = torch.tensor([3000.0, 0.0, 0.0], dtype=F64)
    inside = torch.tensor([[0.0, 0.0, 110.0], [5.0, 0.0, 110.0]], dtype=F64)
    with pytest.raises(ValueError, match="start_positions"):
        env.reset(
            task=Task(
                inside + torch.tensor([60.0, 0.0, 0.0], dtype=F64), torch.ones(2, dtype=F64), bs
            )
        )
    with pytest.raises(ValueError, match="start_weights"):
        env.reset(task=Task(inside, torch.tensor([1.5, 0.5], dtype=F64), bs))


# ---------------------------------------------------------------------- actions
def test_action_errors_and_clipping():
    env = make_env(4, 2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(torch.zeros(2, 4, 4, dtype=F64))
    env.reset()
    nan = torch.full((2, 4, 4), 0.5, dtype=F64)
    nan[1, 2, 3] = math.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(nan)
    with pytest.raises(ValueError, match=r"\(2, 4, 4\).*\(2, 4, 3\)"):
        env.step(torch.zeros(2, 4, 3, dtype=F64))
    with pytest.raises(ValueError, match=r"\(1, 4, 4\)"):
        env.step(torch.zeros(1, 4, 4, dtype=F64))

    actions = random_actions(env)
    actions[0, 0, 0] = -0.2
    actions[0, 1, 3] = 1.7
    actions[0, 3, 2] = 5.0
    clipped = env.step(actions)
    torch.testing.assert_close(
        clipped.info["clipped_fraction"], torch.tensor([3 / 16, 0.0], dtype=F64)
    )
    with pytest.raises(RuntimeError, match="reset"):
        env.step(actions)
    env.reset(task=env.task)
    manual = env.step(actions.clamp(0, 1))
    assert torch.equal(manual.reward, clipped.reward)
    assert torch.equal(manual.info["clipped_fraction"], torch.zeros(2, dtype=F64))
    assert torch.equal(clipped.info["position_m"][0, 0, 0], torch.tensor(-50.0, dtype=F64))
    assert torch.equal(clipped.info["weight"][0, 1], torch.tensor(1.0, dtype=F64))


# ---------------------------------------------------------------------- missions
def test_chained_mission_starts_where_the_first_leg_ended():
    env = make_env(5, 3, seed=8)
    env.reset()
    with pytest.raises(RuntimeError, match="step"):
        env.next_leg(torch.zeros(3, 3, dtype=F64))
    leg1 = env.step(random_actions(env, seed=1))
    bs2 = torch.tensor([[1500.0, 0.0, 0.0], [0.0, -2000.0, 0.0], [800.0, 900.0, 0.0]], dtype=F64)
    observation = env.next_leg(bs2)
    assert torch.equal(env.task.start_positions, leg1.info["position_m"])
    assert torch.equal(env.task.start_weights, leg1.info["weight"])
    assert torch.equal(env.task.bs_position, bs2)
    expected = env.observe(leg1.info["position_m"], leg1.info["weight"], bs2)
    assert torch.equal(observation.obs, expected.obs)
    assert torch.equal(observation.state, expected.state)

    actions2 = random_actions(env, seed=2)
    leg2 = env.step(actions2)
    energy = flight_energy(
        leg1.info["position_m"], leg2.info["position_m"], **env.scenario.uav.flight_kwargs()
    ).energy_j
    torch.testing.assert_close(leg2.info["energy_j"], energy)
    independent = independent_outcome(env.scenario, env.task, actions2, RewardConfig())
    torch.testing.assert_close(leg2.reward, independent["total"], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------- precision
def test_float32_agrees_with_float64():
    env64 = make_env(16, 16, F64, seed=9)
    env32 = make_env(16, 16, torch.float32, seed=9)
    task = env64.sample_tasks()
    actions = random_actions(env64, seed=3)
    env64.reset(task=task)
    env32.reset(task=task)
    r64, r32 = env64.step(actions), env32.step(actions.float())
    for key in ("rate_bps", "gain", "energy_j", "total_energy_j"):
        torch.testing.assert_close(
            r32.info[key].double(), r64.info[key], rtol=1e-4, atol=1e-6, msg=key
        )
    torch.testing.assert_close(r32.reward.double(), r64.reward, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(r32.obs.double(), r64.obs, rtol=0, atol=1e-5)


# ---------------------------------------------------------------------- a good formation
def test_good_compact_formation_scores_high():
    """4 x 4 grid of pitch 2 m at the box edge facing a BS 5 km away, at H_max, all weights 1.

    Measured (paper scenario): gain 16.39 (N = 16); per-agent reward 104.6 when already in
    place (no energy), 91.8 on average from random starts (energy term ~ -13).
    """
    b, n = 64, 16
    env = make_env(n, b, seed=0)
    offsets = torch.arange(4, dtype=F64) * 2.0
    x, y = torch.meshgrid(50.0 - offsets, offsets - 3.0, indexing="ij")
    formation = torch.stack((x.flatten(), y.flatten(), torch.full((n,), 120.0, dtype=F64)), -1)
    ones = torch.ones(n, dtype=F64)
    bs = torch.tensor([5000.0, 0.0, 0.0], dtype=F64)
    actions = actions_for(env, formation.expand(b, n, 3), ones.expand(b, n))

    env.reset(task=Task(formation, ones, bs))
    in_place = env.step(actions)
    assert in_place.info["gain"][0].item() == pytest.approx(n, rel=0.05)
    assert in_place.info["violated_pairs"].max() == 0
    assert 100.0 < in_place.reward.mean().item() < 108.0

    start = env.sample_tasks()
    env.reset(task=Task(start.start_positions, start.start_weights, bs))
    moved = env.step(actions)
    assert 85.0 < moved.reward.mean().item() < 98.0
    # facing away from the BS, the formation is ~100 m from the reference point instead of
    # ~20 m: the U2B term costs 12 x 80 / 142.8 ~ 6.8 more, the rest is unchanged
    env.reset(task=Task(formation, ones, -bs))
    drop = (in_place.reward - env.step(actions).reward).mean().item()
    assert 6.0 < drop < 7.5
