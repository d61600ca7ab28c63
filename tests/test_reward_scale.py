"""The reward-scale study's settings and formation kinds (:mod:`uavcb.studies.reward_scale`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from uavcb.env.core import Task
from uavcb.optimise import start_actions
from uavcb.studies.reward_scale import RewardScaleConfig, formation_kinds


def _config() -> RewardScaleConfig:
    return RewardScaleConfig(num_uavs=4, tasks=1)


def _task(config: RewardScaleConfig) -> Task:
    """Four UAVs on a 40 m square at mid-height, the BS far along +x."""
    scenario = config.scenario
    low, high = np.asarray(scenario.box_low), np.asarray(scenario.box_high)
    centre = (low + high) / 2
    square = np.array(
        [[-20.0, -20.0, 0.0], [20.0, -20.0, 0.0], [-20.0, 20.0, 0.0], [20.0, 20.0, 0]]
    )
    start = torch.as_tensor(centre + square, dtype=torch.float64).unsqueeze(0)
    bs = torch.tensor([[5_000.0, centre[1], 0.0]], dtype=torch.float64)
    return Task(start, torch.ones(1, 4, dtype=torch.float64), bs)


def _actions(positions: np.ndarray, config: RewardScaleConfig) -> np.ndarray:
    scenario = config.scenario
    low, high = np.asarray(scenario.box_low), np.asarray(scenario.box_high)
    return np.concatenate([(positions - low) / (high - low), np.ones((1, 4, 1))], axis=-1)


def test_kinds_follow_the_documented_rule() -> None:
    config = _config()
    task = _task(config)
    start = task.start_positions.numpy()
    reference = np.clip(task.bs_position.numpy(), config.scenario.box_low, config.scenario.box_high)
    toward = start + 0.5 * (reference - start.mean(axis=1))[:, None, :]
    centroid = start.mean(axis=1, keepdims=True)
    cases = {
        "stay": start_actions(task, config.scenario).numpy(),
        "gather": _actions(toward, config),
        "cluster": _actions(centroid + 0.2 * (start - centroid), config),
        "other": _actions(centroid + 1.5 * (start - centroid), config),
    }
    for expected, actions in cases.items():
        kinds, measures = formation_kinds(actions, task, np.array([4.0]), config.scenario, config)
        assert kinds == [expected], (expected, measures)
    _, measures = formation_kinds(cases["gather"], task, np.array([4.0]), config.scenario, config)
    assert measures["approach"][0] == pytest.approx(0.5)
    assert measures["spread_ratio"][0] == pytest.approx(1.0)
    # the gain alone makes a cluster of a formation that neither moved nor shrank much
    kinds, _ = formation_kinds(cases["other"], task, np.array([4.4]), config.scenario, config)
    assert kinds == ["cluster"]


def test_settings_vary_one_factor_at_a_time() -> None:
    config = RewardScaleConfig(
        energy_scales=(0.5, 1.0), to_bs_scales=(1.0, 4.0), cohesion_scales=()
    )
    keys = [setting.key for setting in config.settings]
    assert keys == ["E_ref x0.5", "default", "U2B x4"]
    assert config.settings[2].reward.to_bs_scale == 4.0
    assert config.settings[2].reward.energy_scale == 1.0


@pytest.mark.parametrize(
    "change",
    [
        {"energy_scales": (0.0,)},
        {"energy_scales": ()},
        {"to_bs_scales": (-1.0,)},
        {"learners": ()},
        {"budget": "huge"},
        {"train_overrides": ("epochs",)},
        {"gather_fraction": 0.0},
    ],
)
def test_bad_configs_are_rejected(change: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=next(iter(change))):
        RewardScaleConfig(**change)
