"""Per-task optimisation references (uavcb.optimise): constraints, optimum, fronts, configs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.constants import c as SPEED_OF_LIGHT

from uavcb.env.core import Task, UVAAEnv
from uavcb.env.features import SEPARATION_TOLERANCE_M
from uavcb.optimise import (
    BatchObjective,
    CMAESConfig,
    DEConfig,
    NSGA2Config,
    SearchResult,
    cmaes_search,
    de_search,
    nsga2_front,
    start_actions,
)
from uavcb.physics import pairwise_distances
from uavcb.scenario import ChannelParams, Scenario

F64 = torch.float64
SMALL_CMAES = CMAESConfig(budget=600, population=12, sigma0=0.02)
SMALL_DE = DEConfig(budget=600, population=20)


@pytest.fixture(scope="module")
def paper_tasks() -> tuple[Scenario, Task]:
    """Three seeded tasks of the paper scenario with N = 3."""
    scenario = Scenario(num_uavs=3)
    return scenario, UVAAEnv(scenario, num_envs=3, seed=7, dtype=F64).sample_tasks()


def _outcome(scenario: Scenario, tasks: Task, actions: np.ndarray) -> dict[str, torch.Tensor]:
    """A fresh float64 env's ``info`` (and ``reward``) for ``actions [T, N, 4]``."""
    env = UVAAEnv(scenario, num_envs=actions.shape[0], dtype=F64)
    env.reset(task=tasks)
    result = env.step(torch.as_tensor(actions))
    return {**result.info, "reward": result.reward.mean(dim=-1)}


def _assert_c1_to_c5(scenario: Scenario, info: dict[str, torch.Tensor]) -> None:
    positions, weights = info["position_m"], info["weight"]
    low, high = (
        torch.tensor(scenario.box_low, dtype=F64),
        torch.tensor(scenario.box_high, dtype=F64),
    )
    assert bool(((positions >= low - 1e-9) & (positions <= high + 1e-9)).all())  # C1-C3
    assert bool(((weights >= 0) & (weights <= 1)).all())  # C4
    n = positions.shape[-2]
    off_diagonal = ~torch.eye(n, dtype=torch.bool)
    closest = pairwise_distances(positions)[:, off_diagonal].min()
    assert float(closest) >= scenario.d_min_m - SEPARATION_TOLERANCE_M  # C5
    assert float(info["violated_pairs"].max()) == 0


@pytest.mark.parametrize("search", ["cmaes", "de"])
def test_results_satisfy_c1_to_c5_and_reproduce_in_a_fresh_env(
    search: str, paper_tasks: tuple[Scenario, Task]
) -> None:
    scenario, tasks = paper_tasks
    objective = BatchObjective(tasks, scenario)
    if search == "cmaes":
        results = cmaes_search(objective, SMALL_CMAES)
    else:
        results = de_search(objective, SMALL_DE)
    actions = np.stack([result.actions for result in results])
    assert actions.min() >= 0 and actions.max() <= 1 and actions.shape == (3, 3, 4)
    info = _outcome(scenario, tasks, actions)
    _assert_c1_to_c5(scenario, info)
    for t, result in enumerate(results):
        assert result.feasible and result.violated_pairs == 0
        assert result.reward == pytest.approx(float(info["reward"][t]), rel=1e-12)
        assert result.rate_bps == pytest.approx(float(info["rate_bps"][t]), rel=1e-12)
        assert result.total_energy_j == pytest.approx(float(info["total_energy_j"][t]), abs=1e-9)
        assert 0 < result.evaluations <= 600 and result.wall_time_s > 0
    # The optimisers improve on the start formation (nobody flies, I = 1) they start from.
    stay = _outcome(scenario, tasks, start_actions(tasks, scenario).numpy())["reward"]
    gains = np.array([r.reward for r in results]) - stay.numpy()
    assert gains.min() >= 0 and gains.max() > 1e-3


def test_a_start_that_violates_d_min_is_repaired() -> None:
    """Two UAVs start 0.2 m apart (d_min = 0.5 m): staying is infeasible; the result is not."""
    scenario = Scenario(num_uavs=3)
    start = torch.tensor([[0.0, 0.0, 110.0], [0.2, 0.0, 110.0], [20.0, 5.0, 105.0]], dtype=F64)
    tasks = Task(start[None], torch.ones(1, 3, dtype=F64), torch.tensor([[3000.0, 0.0, 0.0]]))
    objective = BatchObjective(tasks, scenario)
    stay = _outcome(scenario, tasks, start_actions(tasks, scenario).numpy())
    assert float(stay["violated_pairs"][0]) == 1
    (result,) = cmaes_search(objective, CMAESConfig(budget=300, seed_formations=()))
    assert result.feasible
    _assert_c1_to_c5(scenario, _outcome(scenario, tasks, result.actions[None]))


# ----------------------------------------------------------------------------- brute force
def _reduced_task() -> tuple[Scenario, Task]:
    """N = 2 in a 4 m x 4 m box at one altitude with lambda = 5 m: the z actions do nothing and
    the array gain varies on the metre scale, so a grid over (x1, y1, x2, y2) resolves the reward.
    The UAVs start 1 m apart, where the gain (~1.14) is far below what spreading reaches (~2.5),
    while flight energy, cohesion and the pull toward the BS corner trade against it: the optimum
    is interior and far from the start."""
    scenario = Scenario(
        num_uavs=2,
        area_length_m=4.0,
        h_min_m=100.0,
        h_max_m=100.0,
        channel=ChannelParams(carrier_frequency_hz=SPEED_OF_LIGHT / 5.0),
    )
    tasks = Task(
        torch.tensor([[[-0.5, 0.0, 100.0], [0.5, 0.0, 100.0]]], dtype=F64),
        torch.tensor([[0.3, 0.8]], dtype=F64),
        torch.tensor([[2000.0, 1000.0, 0.0]], dtype=F64),
    )
    return scenario, tasks


def _brute_force(objective: BatchObjective) -> float:
    """Best reward by a dense grid and zoomed grids around its best distinct points.

    Weights are fixed at I = 1: for N = 2 the gain is G = (I1 + I2)^2 / (I1^2 + I2^2 + 2 c I1 I2)
    with |c| < 1, and 2 / (1 + c) - G(t = I2 / I1) = (1 - c)(1 - t)^2 / ((1 + t^2 + 2 c t)(1 + c))
    >= 0, so equal weights are optimal and nothing else depends on them.
    """

    def score(xy: np.ndarray) -> np.ndarray:
        actions = np.ones((xy.shape[0], 8))
        actions[:, [0, 1, 4, 5]] = xy
        return objective(actions, np.zeros(xy.shape[0], dtype=np.int64)).reward

    def grid(centre: np.ndarray, half: float, points: int) -> np.ndarray:
        axis = np.linspace(-half, half, points)
        offsets = np.stack(np.meshgrid(axis, axis, axis, axis, indexing="ij"), -1).reshape(-1, 4)
        return np.clip(centre + offsets, 0.0, 1.0)

    coarse = grid(np.full(4, 0.5), 0.5, 17)  # 0.25 m pitch
    rewards = score(coarse)
    starts: list[np.ndarray] = []
    for row in np.argsort(-rewards):
        if all(np.abs(coarse[row] - s).max() > 0.1 for s in starts):
            starts.append(coarse[row])
        if len(starts) == 4:
            break
    best = -np.inf
    for centre in starts:
        half = 0.0625
        for _ in range(6):  # pitch 0.0625 m, then 4x finer each time, to 6e-5 m
            local = grid(centre, half, 9)
            rewards = score(local)
            centre, half = local[rewards.argmax()], half / 4
        best = max(best, float(rewards.max()))
    return best


@pytest.fixture(scope="module")
def reduced() -> tuple[BatchObjective, float, float]:
    scenario, tasks = _reduced_task()
    objective = BatchObjective(tasks, scenario)
    stay = float(objective(start_actions(tasks, scenario).reshape(1, -1).numpy(), [0]).reward[0])
    return objective, _brute_force(objective), stay


@pytest.mark.parametrize(
    "search",
    [
        lambda o: cmaes_search(o, CMAESConfig(budget=2500, sigma0=0.2, seed_formations=())),
        lambda o: de_search(o, DEConfig(budget=2500, population=30, init_sigma=0.3)),
    ],
    ids=["cmaes", "de"],
)
def test_optimisers_reach_the_brute_force_optimum(search, reduced) -> None:  # noqa: ANN001
    objective, brute, stay = reduced
    assert brute > stay + 40  # the start is far from optimal: the test can fail
    (result,) = search(objective)
    assert result.feasible
    assert result.reward >= brute - 1e-3


# ----------------------------------------------------------------------------- Pareto front
def test_pareto_front_is_feasible_non_dominated_and_starts_at_zero_energy(
    paper_tasks: tuple[Scenario, Task],
) -> None:
    scenario, tasks = paper_tasks
    objective = BatchObjective(tasks, scenario)
    fronts = nsga2_front(objective, NSGA2Config(budget=600, population=30))
    stay = _outcome(scenario, tasks, start_actions(tasks, scenario).numpy())
    for t, front in enumerate(fronts):
        k = front.rate_bps.size
        assert k >= 3 and front.actions.shape == (k, 3, 4)
        assert np.all(np.diff(front.total_energy_j) >= 0)
        assert front.total_energy_j[0] <= 1e-9
        assert front.rate_bps[0] >= float(stay["rate_bps"][t]) * (1 - 1e-12)
        for i in range(k):  # no point is dominated by another
            others = np.arange(k) != i
            better = (front.rate_bps[others] >= front.rate_bps[i]) & (
                front.total_energy_j[others] <= front.total_energy_j[i]
            )
            strictly = (front.rate_bps[others] > front.rate_bps[i]) | (
                front.total_energy_j[others] < front.total_energy_j[i]
            )
            assert not (better & strictly).any()
        single = tasks.map(
            lambda tensor, row=t, copies=k: tensor[row : row + 1].expand(copies, *tensor.shape[1:])
        )
        info = _outcome(scenario, single, front.actions)
        _assert_c1_to_c5(scenario, info)
        np.testing.assert_allclose(info["rate_bps"].numpy(), front.rate_bps, rtol=1e-12)
        np.testing.assert_allclose(
            info["total_energy_j"].numpy(), front.total_energy_j, rtol=1e-12, atol=1e-9
        )
        assert front.evaluations == 600


# ----------------------------------------------------------------------------- determinism
def _signature(results: list[SearchResult]) -> np.ndarray:
    return np.stack([result.actions for result in results])


def test_searches_are_deterministic_under_a_seed(paper_tasks: tuple[Scenario, Task]) -> None:
    scenario, tasks = paper_tasks
    objective = BatchObjective(tasks, scenario)
    small = CMAESConfig(budget=200, population=8)
    first, again = cmaes_search(objective, small), cmaes_search(objective, small)
    np.testing.assert_array_equal(_signature(first), _signature(again))
    other = cmaes_search(objective, dataclasses.replace(small, seed=1))
    assert not np.array_equal(_signature(first), _signature(other))
    de = DEConfig(budget=200, population=10)
    np.testing.assert_array_equal(
        _signature(de_search(objective, de)), _signature(de_search(objective, de))
    )
    moo = NSGA2Config(budget=120, population=12)
    fronts = [nsga2_front(objective, moo)[0], nsga2_front(objective, moo)[0]]
    np.testing.assert_array_equal(fronts[0].actions, fronts[1].actions)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("factory", "changes", "field"),
    [
        (CMAESConfig, {"budget": 0}, "budget"),
        (CMAESConfig, {"seed": -1}, "seed"),
        (CMAESConfig, {"sigma0": 0.0}, "sigma0"),
        (CMAESConfig, {"sigma0": 2.0}, "sigma0"),
        (CMAESConfig, {"population": 1}, "population"),
        (CMAESConfig, {"seed_formations": ("hexagon",)}, "seed_formations"),
        (DEConfig, {"population": 3}, "population"),
        (DEConfig, {"recombination": 1.5}, "recombination"),
        (DEConfig, {"mutation": (1.0, 0.5)}, "mutation"),
        (DEConfig, {"strategy": "best9bin"}, "strategy"),
        (DEConfig, {"init_sigma": 0.0}, "init_sigma"),
        (NSGA2Config, {"population": 2}, "population"),
    ],
)
def test_bad_configs_raise_one_line_errors(factory, changes, field) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match=field) as error:
        factory(**changes)
    assert "\n" not in str(error.value)


def test_budget_below_one_generation_and_bad_candidates_are_errors(
    paper_tasks: tuple[Scenario, Task],
) -> None:
    scenario, tasks = paper_tasks
    objective = BatchObjective(tasks, scenario)
    with pytest.raises(ValueError, match="budget"):
        cmaes_search(objective, CMAESConfig(budget=10, population=12))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        objective(np.full((1, 12), 1.5), [0])
    with pytest.raises(ValueError, match="shape"):
        objective(np.zeros((2, 12)), [0])


def test_global_search_beats_local_and_records_its_start(paper_tasks) -> None:
    """The global reference is feasible, at least as good as the local CMA-ES and as every
    start it tried, and names the start its winner descends from."""
    from uavcb.optimise import TINY_GLOBAL_SEARCH, cluster_actions, global_search

    scenario, tasks = paper_tasks
    config = TINY_GLOBAL_SEARCH
    objective = BatchObjective(tasks, scenario)
    best = global_search(objective, config)
    local = cmaes_search(BatchObjective(tasks, scenario), SMALL_CMAES)
    clusters, labels = cluster_actions(
        tasks,
        scenario,
        shapes=config.cluster_shapes,
        spacings_wavelengths=config.cluster_spacings_wavelengths,
        centre_fractions=config.centre_fractions,
        gradient_steps=config.gradient_steps,
    )
    assert len(labels) == clusters.shape[1] == config.num_clusters
    scored = BatchObjective(tasks, scenario)(
        clusters.flatten(start_dim=-2).reshape(-1, 12).numpy(),
        np.repeat(np.arange(3), clusters.shape[1]),
    )
    feasible = np.where(scored.violated_pairs == 0, scored.reward, -np.inf).reshape(3, -1)
    for task, (g, lo) in enumerate(zip(best, local, strict=True)):
        assert g.feasible and g.violated_pairs == 0
        assert g.reward >= lo.reward - 1e-9
        assert g.reward >= feasible[task].max() - 1e-9
        assert g.start and g.stage
        assert objective.evaluations[task] <= config.budget


def test_directivity_shape_keeps_d_min_and_raises_the_gain() -> None:
    from uavcb.optimise import directivity_shape
    from uavcb.physics import array_gain

    scenario = Scenario(num_uavs=8)
    lam = scenario.channel.wavelength
    grid = torch.cartesian_prod(*(torch.arange(2, dtype=F64),) * 3) * 4.5 * lam
    theta, phi = torch.tensor([1.6], dtype=F64), torch.tensor([0.3], dtype=F64)
    moved = directivity_shape(grid[None], theta, phi, scenario, steps=200)
    upper = torch.triu(torch.ones(8, 8, dtype=torch.bool), 1)
    assert pairwise_distances(moved)[0][upper].min() >= scenario.d_min_m
    ones = torch.ones(1, 8, dtype=F64)
    assert array_gain(moved, ones, theta, phi, lam) > array_gain(grid[None], ones, theta, phi, lam)
