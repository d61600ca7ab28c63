"""The env's outputs equal saved reference outputs (``tests/data/env_reference.pt``).

The reference was computed at commit dfea515, before the env's performance rewrite (issue 13),
in float64 on CPU: seeds 0-2, N in {2, 3, 16}, every observation and global-state kind (N = 16:
the default kinds), with actions that clip and pairs that violate d_min. Regenerate it only for
a deliberate change of results: ``python tests/test_env_reference.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from uavcb.env import EnvConfig, UVAAEnv
from uavcb.env.features import REWARD_VECTOR
from uavcb.scenario import Scenario

REFERENCE = Path(__file__).parent / "data" / "env_reference.pt"
CASES = [
    (num_uavs, seed, observation, global_state)
    for num_uavs in (2, 3, 16)
    for seed in (0, 1, 2)
    for observation, global_state in (
        ("enhanced", "agent_specific"),
        ("plain", "ep"),
        ("enhanced", "fp"),
    )
    if num_uavs < 16 or global_state == "agent_specific"  # N = 16: the default only (file size)
]
NUM_ENVS = 2
RENAMED = {"info/positions": "info/position_m", "info/weights": "info/weight"}
"""Info keys renamed since the reference was saved (one set of names with the adapters)."""


def case_key(num_uavs: int, seed: int, observation: str, global_state: str) -> str:
    return f"n{num_uavs}-s{seed}-{observation}-{global_state}"


def outputs(
    num_uavs: int, seed: int, observation: str, global_state: str
) -> dict[str, torch.Tensor]:
    """Reset and step outputs of one case (float64, CPU), flat by name."""
    env = UVAAEnv(
        Scenario(num_uavs=num_uavs),
        num_envs=NUM_ENVS,
        seed=seed,
        dtype=torch.float64,
        config=EnvConfig(observation=observation, global_state=global_state),
    )
    reset = env.reset()
    generator = torch.Generator().manual_seed(100 + seed)
    # Some actions outside [0, 1] (clipped); agent 1 of task 0 lands 0.2 m from agent 0 (< d_min).
    actions = 1.2 * torch.rand(NUM_ENVS, num_uavs, 4, generator=generator, dtype=torch.float64)
    actions[0, 1] = actions[0, 0].clamp(0.0, 1.0)
    actions[0, 1, 0] += 0.2 / env.scenario.area_length_m
    result = env.step(actions)
    flat = {
        "reset/obs": reset.obs,
        "reset/state": reset.state,
        "step/obs": result.obs,
        "step/state": result.state,
        "step/reward": result.reward,
    }
    flat |= {f"info/{name}": value for name, value in result.info.items()}
    return {name: value.contiguous() for name, value in flat.items()}


@pytest.mark.parametrize(("num_uavs", "seed", "observation", "global_state"), CASES)
def test_outputs_equal_the_reference(num_uavs, seed, observation, global_state):
    saved = torch.load(REFERENCE)[case_key(num_uavs, seed, observation, global_state)]
    reference = {RENAMED.get(name, name): value for name, value in saved.items()}
    now = outputs(num_uavs, seed, observation, global_state)
    # The safety layer's info keys came later (with it off they report no projection), and so
    # did the reward terms as one vector and the physical objectives (checked below).
    added = {
        "info/violated_pairs_decided",
        "info/safety_energy_j",
        "info/safety_displacement_m",
        "info/reward_vector",
        "info/objectives",
    }
    assert now.keys() == reference.keys() | added
    for name, expected in reference.items():
        torch.testing.assert_close(now[name], expected, rtol=1e-10, atol=1e-10, msg=name)
    torch.testing.assert_close(now["info/violated_pairs_decided"], now["info/violated_pairs"])
    assert not now["info/safety_energy_j"].any() and not now["info/safety_displacement_m"].any()
    terms = [reference[f"info/reward/{name}"] for name in REWARD_VECTOR]
    terms[0] = terms[0].unsqueeze(-1).expand_as(terms[1])
    terms[-1] = -terms[-1]
    torch.testing.assert_close(now["info/reward_vector"], torch.stack(terms, dim=-1))
    torch.testing.assert_close(
        now["info/objectives"],
        torch.stack((reference["info/rate_bps"], reference["info/total_energy_j"]), dim=-1),
    )


def test_reference_has_violations_and_clipping():
    reference = torch.load(REFERENCE)[case_key(16, 0, "enhanced", "agent_specific")]
    assert reference["info/violated_pairs"][0] >= 1
    assert (reference["info/clipped_fraction"] > 0).all()


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    torch.save({case_key(*case): outputs(*case) for case in CASES}, REFERENCE)
