"""The hover error acts where outcomes are computed (issue 26: it was silently ignored)."""

from __future__ import annotations

import pytest
import torch

from uavcb.env.core import EnvConfig, Task, UVAAEnv
from uavcb.optimise import BatchObjective
from uavcb.runs.policy import load_policy
from uavcb.scenario import Scenario

F64 = torch.float64
DRAWS = 4000


def _repeated(scenario: Scenario, hover_error: str, batch: int, seed: int = 0) -> UVAAEnv:
    """``batch`` copies of one task, every UAV staying at its start with I = 1."""
    env = UVAAEnv(
        scenario, num_envs=batch, seed=seed, dtype=F64, config=EnvConfig(hover_error=hover_error)
    )
    task = UVAAEnv(scenario, seed=3, dtype=F64).sample_tasks()
    env.reset(
        task=Task(task.start_positions[0], torch.ones(scenario.num_uavs), task.bs_position[0])
    )
    return env


def _stay(env: UVAAEnv) -> torch.Tensor:
    ones = torch.ones(env.num_envs, env.num_agents, dtype=F64)
    return env.targets_to_actions(env.task.start_positions, ones)


@pytest.mark.parametrize("sync", ["open", "closed"])
@pytest.mark.parametrize("std_m", [0.01, 0.05])
def test_sampled_gain_averages_to_the_closed_form(sync, std_m):
    # a compact cluster, where the closed loop's cross terms matter too
    scenario = Scenario(
        num_uavs=4,
        area_length_m=1.0,
        h_max_m=101.0,
        position_error_std_m=std_m,
        position_sync=sync,
    )
    sampled = _repeated(scenario, "sampled", DRAWS)
    gains = sampled.step(_stay(sampled)).info["gain"]
    expected_env = _repeated(scenario, "expected", 1)
    expected = expected_env.step(_stay(expected_env)).info["gain"][0]
    nominal_env = _repeated(scenario.with_(position_error_std_m=0.0), "sampled", 1)
    nominal = nominal_env.step(_stay(nominal_env)).info["gain"][0]
    assert gains.std() > 0  # every draw differs
    standard_error = float(gains.std()) / DRAWS**0.5
    # the closed form is the ratio of the expectations: E[G] to second order (module docstring)
    assert float(gains.mean()) == pytest.approx(float(expected), abs=5 * standard_error + 2e-3)
    if sync == "open":
        assert float(expected) < float(nominal) - 0.05  # the error costs gain


def test_hover_error_changes_reward_and_rate_as_the_gain():
    scenario = Scenario(num_uavs=4, position_error_std_m=0.02)
    env = _repeated(scenario, "expected", 1)
    erring = env.step(_stay(env))
    nominal_env = _repeated(scenario.with_(position_error_std_m=0.0), "expected", 1)
    nominal = nominal_env.step(_stay(nominal_env))
    shift = env.config.reward.weights[0] * (erring.info["gain"] - nominal.info["gain"]) / 4
    torch.testing.assert_close(erring.reward, nominal.reward + shift.unsqueeze(-1))
    torch.testing.assert_close(erring.info["reward/transmission"], erring.info["gain"] / 4)
    assert float(erring.info["rate_bps"][0]) < float(nominal.info["rate_bps"][0])
    torch.testing.assert_close(erring.info["position_m"], nominal.info["position_m"])
    torch.testing.assert_close(erring.info["total_energy_j"], nominal.info["total_energy_j"])


def test_no_error_draws_nothing():
    scenario = Scenario(num_uavs=4)
    env = _repeated(scenario, "sampled", 8)
    state = env.generator.get_state()
    env.step(_stay(env))
    assert torch.equal(env.generator.get_state(), state)


def test_deployed_evaluation_and_the_references_report_the_expectation():
    scenario = Scenario(num_uavs=4, position_error_std_m=0.02, position_sync="closed")
    stay = load_policy("stay", scenario=scenario, dtype="float64")
    tasks = UVAAEnv(scenario, num_envs=6, seed=1, dtype=F64).sample_tasks()
    deployed = stay.make_env(6, seed=0)
    assert deployed.config.hover_error == "expected"
    first = deployed.step(stay(deployed.reset(task=tasks)))
    second = deployed.step(stay(deployed.reset(task=tasks)))
    torch.testing.assert_close(first.info["gain"], second.info["gain"])  # no draw
    actions = stay.absolute_actions(tasks, deployed=True)
    reference = BatchObjective(tasks, scenario)(actions.flatten(1).numpy(), list(range(6)))
    torch.testing.assert_close(torch.from_numpy(reference.gain), first.info["gain"])
    torch.testing.assert_close(torch.from_numpy(reference.reward), first.reward.mean(dim=-1))
    torch.testing.assert_close(torch.from_numpy(reference.rate_bps), first.info["rate_bps"])
