"""One scoring protocol for any decision rule (issue 26): a run, a baseline, any callable."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from uavcb.env.core import Observation
from uavcb.evaluate import Replay, score
from uavcb.experiments.tasks import run_task_set
from uavcb.runs import baseline_config, load_policy
from uavcb.runs.scoring import PROTOCOLS, TASK_SETS
from uavcb.scenario import Scenario
from uavcb.validation import InputError

SCENARIO = Scenario(num_uavs=3)


def _centre(observation: Observation) -> torch.Tensor:
    """A parameter-free outside policy: every UAV to the box centre at full weight."""
    return torch.full((*observation.obs.shape[:2], 4), 0.5, dtype=observation.obs.dtype)


def test_a_parameter_free_callable_is_scored_under_the_protocol():
    config = replace(baseline_config("stay", SCENARIO), eval_tasks=8)
    report = score(_centre, config)
    assert report["task_set"] in TASK_SETS and report["protocol"] in PROTOCOLS
    assert report["protocol"] == "deployed"
    # all three decided the same point: the safety layer separates them
    assert report["eval/violations_decided"] == pytest.approx(3.0)
    assert report["eval/violations"] == 0.0
    assert report["eval/safety_energy_j"] > 0
    assert report["eval/energy_j"] > 0 and report["latency_ms_per_task_batched"] > 0
    with pytest.raises(InputError, match="config"):
        score(_centre)


def test_stay_is_zero_against_stay_and_a_baseline_matches_its_policy():
    config = replace(baseline_config("stay", SCENARIO), eval_tasks=8)
    stay = load_policy("stay", scenario=SCENARIO)
    assert score(replace(stay, config=config))["eval/vs_stay"] == pytest.approx(0.0, abs=1e-4)
    laa = score(load_policy("laa", scenario=SCENARIO))
    assert laa["eval/vs_stay"] < 0  # flying costs energy; far apart, no gain to win
    assert laa["eval/reward"] == pytest.approx(
        laa["eval/vs_stay"] + score(stay)["eval/reward"], abs=1e-4
    )


def test_an_optimisers_decisions_replayed_score_as_the_policy_that_made_them():
    laa = load_policy("laa", scenario=SCENARIO)
    tasks = run_task_set(laa.config)
    decisions = laa.absolute_actions(tasks, deployed=True)
    replayed = score(Replay(decisions), laa.config, tasks)
    direct = score(laa)
    for key in ("eval/reward", "eval/vs_stay", "eval/gain", "eval/energy_j"):
        assert replayed[key] == pytest.approx(direct[key], rel=1e-4), key
    with pytest.raises(InputError, match="tasks"):
        score(Replay(decisions), laa.config)
