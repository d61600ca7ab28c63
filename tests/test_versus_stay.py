"""The versus-stay study (learners against doing nothing) and the HATRPO-UCB-D entry."""

from __future__ import annotations

import pytest
import torch

from uavcb.experiments.runner import compute_study
from uavcb.experiments.study import StudyContext
from uavcb.optimise.robust import ROBUST
from uavcb.registry import get_algorithm
from uavcb.runs.config import build_config, build_learner, make_env
from uavcb.studies.versus_stay import (
    TARGETS,
    VERSUS_STAY,
    VERSUS_STAY_PRESETS,
    VersusStayConfig,
)


@pytest.fixture(scope="module")
def study(tiny_context: StudyContext):
    return compute_study(VERSUS_STAY, VERSUS_STAY_PRESETS["tiny"], tiny_context)


def test_every_chosen_variant_and_baseline_is_compared(study) -> None:
    methods = [row["method"] for row in study.rows]
    assert methods[:3] == ["stay", "LAA", "RAA"]
    assert methods[-1] == ROBUST
    assert len(methods) == 3 + len(study.config.variants) + 1


def test_stay_is_the_zero_of_every_difference(study) -> None:
    stay = study.rows[0]
    assert stay["reward_vs_stay"] == stay["reward_vs_stay_ci_low"] == 0.0
    assert stay["at_least_stay_pct"] == 100.0
    assert stay["energy_kj"] < 1e-6  # float32 decoding of the start: micro-joules


def test_every_deployed_decision_respects_c5(study) -> None:
    for row in study.rows[:-1]:
        assert row["violated_pairs"] == 0.0, row["method"]


def test_the_robust_reference_dominates_every_method(study) -> None:
    """It is started from every method's decision, so no method beats it."""
    for row in study.rows[:-1]:
        assert row["robust_pct"] <= 100.0 + 1e-9, row["method"]
    by_task = {}
    for row in study.tasks:
        if row["task_set"] == "optimality-gap":
            assert row["expected_reward"] <= row["robust_reward"] + 1e-9
            by_task.setdefault(row["task"], set()).add(row["robust_reward"])
    assert all(len(values) == 1 for values in by_task.values())


def test_targets_are_reported_for_learned_methods(study) -> None:
    ours = next(row for row in study.rows if row["method"] == "HATRPO-UCB-D (ours)")
    for name in TARGETS:
        assert isinstance(ours[f"target_{name}"], bool)
    assert ours["target_violated_pairs"]
    assert ours["latency_us_per_task"] > 0


def test_task_rows_cover_every_seed_and_task(study) -> None:
    config = study.config
    evaluation = [row for row in study.tasks if row["task_set"] == "evaluation"]
    gap = [row for row in study.tasks if row["task_set"] == "optimality-gap"]
    learned = len(config.variants) * config.seeds
    assert len(gap) == (3 + learned) * config.gap_tasks
    assert len(evaluation) % (3 + learned) == 0


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"variants": ("absolute", "nope")}, "variants must be keys of"),
        ({"variants": ()}, "variants must be keys of"),
        ({"position_sync": "half"}, "position_sync must be one of"),
        ({"position_error_std_m": -0.01}, "position_error_std_m must be a finite number >= 0"),
        ({"budget": "huge"}, "budget must be one of"),
        ({"run_overrides": ("env.reward.energy_scale",)}, "run_overrides must look like"),
    ],
)
def test_bad_config_names_the_field(changes, message) -> None:
    with pytest.raises(ValueError, match=message):
        VersusStayConfig(**changes)


def test_hatrpo_ucb_d_starts_at_stay_and_explores_far() -> None:
    """Cubic displacement actions over +-L/2 and the safety layer in training: the initial
    deterministic decision keeps every UAV within millimetres of its start, while the sampled
    exploration still reaches moves of metres to tens of metres."""
    spec = get_algorithm("hatrpo-ucb-d")
    assert spec.overrides["env"]["action_mode"] == "displacement"
    config = build_config("hatrpo-ucb-d", overrides=["scenario.num_uavs=4"])
    assert config.env.enforce_separation and config.env.displacement_exponent == 3.0
    env = make_env(config, num_envs=256, seed=0)
    learner = build_learner(config, env)
    observation = env.reset()
    start = env.task.start_positions
    deterministic = learner.act(observation.obs, observation.state, deterministic=True)
    moves = torch.linalg.vector_norm(
        env.actions_to_targets(deterministic.actions)[0] - start, dim=-1
    )
    assert float(moves.max()) < 0.01
    sampled = learner.act(observation.obs, observation.state).actions
    moves = torch.linalg.vector_norm(env.actions_to_targets(sampled)[0] - start, dim=-1)
    assert float(moves.median()) > 0.5 and float(moves.max()) > 10.0


def test_run_overrides_reach_every_variant() -> None:
    config = VersusStayConfig(
        variants=("absolute", "ours"), run_overrides=("env.reward.energy_scale=4.0",)
    )
    assert [variant.key for variant in config.chosen_variants] == ["absolute", "ours"]
    for variant in config.chosen_variants:
        assert variant.overrides[-1] == "env.reward.energy_scale=4.0"


def test_reward_terms_add_up_to_the_difference_to_stay(study) -> None:
    """With no violation flown, the weighted terms' differences sum to the reward's."""
    from uavcb.experiments.comparison import TERMS

    for row in study.rows[:-1]:
        total = sum(row[f"vs_stay_{name}"] for name in TERMS)
        assert total == pytest.approx(row["reward_vs_stay"], abs=1e-4), row["method"]
    assert all(study.rows[0][f"vs_stay_{name}"] == 0.0 for name in TERMS)
