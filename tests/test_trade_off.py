"""The trade-off study: one preference-conditioned policy against specialists and NSGA-II."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavcb.experiments.runner import compute_study
from uavcb.experiments.study import StudyContext
from uavcb.optimise.robust import ROBUST
from uavcb.registry import label_of
from uavcb.studies.trade_off import (
    TARGETS,
    TRADE_OFF,
    TRADE_OFF_PRESETS,
    TradeOffConfig,
    _expected_utility,
    _normalised,
)

TINY = TRADE_OFF_PRESETS["tiny"]


@pytest.fixture(scope="module")
def study(tiny_context: StudyContext):
    return compute_study(TRADE_OFF, TINY, tiny_context)


def test_every_scale_compares_stay_specialists_the_policy_and_the_reference(study):
    for scale in TINY.energy_scales:
        methods = [row["method"] for row in study.rows if row["energy_scale"] == scale]
        assert methods[0] == "stay" and methods[-1] == ROBUST
        assert label_of("hatrpo-ucb-pc") in methods and label_of("hatrpo-ucb-d") in methods
    for row in study.rows:
        if row["method"] != ROBUST:
            assert row["robust_pct"] <= 100.0 + 1e-9, row
            assert row["violated_pairs"] == 0.0, row


def test_nsga2_seeded_with_the_policy_dominates_its_points(study):
    """NSGA-II starts from seed 0's decisions, so its front's hypervolume and expected utility
    are at least the policy's; both error levels are compared on every front task."""
    assert {(row["task"], row["sigma_m"]) for row in study.fronts} == {
        (0, 0.0),
        (0, TINY.position_error_std_m),
    }
    for row in study.fronts:
        if row["seed"] == 0:
            assert row["hypervolume_policy"] <= row["hypervolume_nsga2"] + 1e-12
            assert row["utility_loss"] >= -1e-12
        assert row["nsga2_s_per_task"] > 0 and row["policy_latency_us_per_task"] > 0
    sources = {row["source"] for row in study.points}
    assert "NSGA-II" in sources and len(sources) == 1 + TINY.seeds
    assert set(study.targets) == set(TARGETS)


def test_normalised_objectives_and_expected_utility():
    points = _normalised(np.array([10.0, 12.0]), np.array([0.0, 50.0]), np.array(10.0), 100.0)
    np.testing.assert_allclose(points, [[0.0, 0.0], [-0.2, 0.5]])
    weights = np.array([0.0, 1.0])  # energy only: stay's 0; rate only: the second's +0.2
    assert _expected_utility(points, weights) == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"energy_scales": (0.1,)}, "energy_scales must lie in the conditioned method's range"),
        ({"energy_scales": ()}, "energy_scales must lie"),
        ({"pareto_tasks": 3, "gap_tasks": 2}, "pareto_tasks must be <= gap_tasks"),
        ({"specialists": ("nope",)}, "specialists must be trainable algorithms"),
        ({"specialists": ("stay",)}, "specialists must be trainable algorithms"),
        ({"front_preferences": 1}, "front_preferences"),
    ],
)
def test_bad_configs_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(TINY, **changes)


def test_the_grid_holds_the_policy_and_a_specialist_per_scale():
    keys = [variant.key for variant in TradeOffConfig().variants]
    assert keys[0] == "conditioned"
    assert len(keys) == 1 + 2 * 5
    assert "hatrpo-ucb-d-x0.25" in keys and "hatrpo-ucb-x4" in keys
