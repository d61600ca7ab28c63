"""NSGA-II per-task Pareto fronts (pymoo) of rate and total flight energy (paper Eq.
optimization_problem_1: maximise the rate, minimise the energy).

One pymoo NSGA-II per task (ask/tell), the T populations scored in one env batch per
generation, C5 as ``N (N - 1) / 2`` inequality constraints; the front is the non-dominated set
of every feasible candidate scored (:class:`ParetoFront`): a per-task *reference*, not a
baseline.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.evaluator import Evaluator
from pymoo.core.problem import Problem
from pymoo.core.termination import NoTermination
from pymoo.problems.static import StaticProblem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from tqdm import tqdm

from uavcb.env.core import ACTION_DIM
from uavcb.env.features import SEPARATION_TOLERANCE_M
from uavcb.optimise.common import SearchConfig, check_budget, task_rngs
from uavcb.optimise.objective import Array, BatchObjective, Evaluation, Index
from uavcb.optimise.starts import seed_candidates, spread_population
from uavcb.validation import check_int, check_positive

__all__ = ["NSGA2Config", "ParetoFront", "nsga2_front"]


@dataclass(frozen=True, kw_only=True)
class NSGA2Config(SearchConfig):
    """NSGA-II (pymoo) for the Pareto front of rate and total flight energy."""

    budget: int = 10_000
    """Candidate evaluations per task (generations = budget // population)."""
    population: int = 100
    """Population size; also the offspring per generation."""
    init_sigma: float = 0.2
    """Largest spread of the initial population around the start formation [action units]
    (spreads from 0 up to this cover the front from staying to flying far)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "population", minimum=4)
        check_positive(self, "init_sigma")


@dataclass(frozen=True)
class ParetoFront:
    """Non-dominated feasible (rate, energy) trade-offs of one task, by increasing energy."""

    actions: Array
    """``[K, N, 4]`` actions of the front's points (float64, in [0, 1])."""
    rate_bps: Array
    """``[K]`` transmission rate [bit/s] (to maximise)."""
    total_energy_j: Array
    """``[K]`` flight energy of the swarm [J] (to minimise)."""
    reward: Array
    """``[K]`` scalarised reward of each point (for reference)."""
    gain: Array
    """``[K]`` linear array gain."""
    evaluations: int
    """Candidates scored for this task."""
    wall_time_s: float
    """Wall time of the search per task [s] (the batched search's time divided by T)."""


def _concatenated(evaluations: Sequence[Evaluation]) -> Evaluation:
    return Evaluation(*(np.concatenate(parts) for parts in zip(*evaluations, strict=True)))


def _front(candidates: Array, evaluation: Evaluation) -> dict[str, Array]:
    """The non-dominated feasible points of a task's archive, duplicates removed (none if no
    candidate was feasible)."""
    feasible = evaluation.violated_pairs == 0
    objectives = np.stack((-evaluation.rate_bps, evaluation.total_energy_j), axis=-1)[feasible]
    keep = np.flatnonzero(feasible)
    front = np.zeros(0, dtype=np.int64)
    if keep.size:
        front = np.asarray(NonDominatedSorting().do(objectives, only_non_dominated_front=True))
    rows = keep[front]
    _, unique = np.unique(objectives[front], axis=0, return_index=True)
    rows = rows[unique]
    rows = rows[np.argsort(evaluation.total_energy_j[rows], kind="stable")]
    return {
        "actions": candidates[rows].reshape(rows.size, -1, ACTION_DIM),
        "rate_bps": evaluation.rate_bps[rows],
        "total_energy_j": evaluation.total_energy_j[rows],
        "reward": evaluation.reward[rows],
        "gain": evaluation.gain[rows],
    }


def nsga2_front(
    objective: BatchObjective,
    config: NSGA2Config | None = None,
    progress: bool = False,
    initial: Array | None = None,
) -> list[ParetoFront]:
    """Pareto fronts of rate (maximised) and total flight energy (minimised) per task.

    One pymoo NSGA-II per task (ask/tell; SBX crossover and polynomial mutation, pymoo's
    defaults), the T populations scored in one env batch per generation. C5 enters as one
    inequality constraint per pair, ``(d_min - tolerance) - d_ij <= 0`` (the env's test of a
    violation). The initial population holds the seeds, the ``initial`` candidates and the start
    formation perturbed with spreads up to ``init_sigma``; the front is the non-dominated set of
    every feasible candidate evaluated (so the start formation's zero-energy point is on it when
    feasible, and every feasible ``initial`` candidate is on it or dominated by it).

    Args:
        objective: the T tasks.
        config: budget and settings.
        progress: show a progress bar.
        initial: ``[T, K, 4N]`` more candidates per task for the initial population (e.g. other
            methods' decisions, so that the front is the best known one), in [0, 1].

    Returns:
        One :class:`ParetoFront` per task.

    Raises:
        ValueError: a budget below one generation, or more seeds than the population holds.
    """
    config = config or NSGA2Config()
    tic = time.perf_counter()
    start_count = objective.evaluations.copy()
    population = config.population
    generations = check_budget(config, population, separate_seeds=False)
    num_tasks = objective.num_tasks
    pairs = objective.num_agents * (objective.num_agents - 1) // 2
    problem = Problem(n_var=objective.dimension, n_obj=2, n_ieq_constr=pairs, xl=0.0, xu=1.0)
    seeds = seed_candidates(objective.tasks, objective.scenario, config.seed_formations)
    if initial is not None:
        seeds = np.concatenate((seeds, np.asarray(initial, dtype=np.float64)), axis=1)
    if seeds.shape[1] > population:
        raise ValueError(
            f"population must hold the {seeds.shape[1]} seed candidates, got {population}"
        )
    algorithms = []
    for task, rng in enumerate(task_rngs(config.seed, num_tasks)):
        init = spread_population(seeds[task], population, config.init_sigma, rng)
        algorithm = NSGA2(pop_size=population, sampling=init)
        algorithm.setup(problem, termination=NoTermination(), seed=int(rng.integers(2**31)))
        algorithms.append(algorithm)
    threshold = objective.scenario.d_min_m - SEPARATION_TOLERANCE_M
    archive: list[tuple[Array, Index, Evaluation]] = []
    for _ in tqdm(range(generations), desc="NSGA-II", disable=not progress, dynamic_ncols=True):
        offspring = [algorithm.ask() for algorithm in algorithms]
        sizes = [len(pop) for pop in offspring]
        candidates = np.clip(np.concatenate([pop.get("X") for pop in offspring]), 0.0, 1.0)
        index = np.repeat(np.arange(num_tasks), sizes)
        evaluation = objective(candidates, index)
        archive.append((candidates, index, evaluation))
        bounds = np.cumsum([0, *sizes])
        for task, (algorithm, pop) in enumerate(zip(algorithms, offspring, strict=True)):
            rows = slice(bounds[task], bounds[task + 1])
            scored = StaticProblem(
                problem,
                F=np.stack((-evaluation.rate_bps[rows], evaluation.total_energy_j[rows]), axis=-1),
                G=threshold - evaluation.separations_m[rows],
            )
            Evaluator().eval(scored, pop)
            algorithm.tell(infills=pop)
    candidates = np.concatenate([entry[0] for entry in archive])
    index = np.concatenate([entry[1] for entry in archive])
    merged = _concatenated([entry[2] for entry in archive])
    wall = (time.perf_counter() - tic) / num_tasks
    evaluations = objective.evaluations - start_count
    fronts = []
    for task in range(num_tasks):
        mine = index == task
        points = _front(candidates[mine], Evaluation(*(a[mine] for a in merged)))
        fronts.append(ParetoFront(**points, evaluations=int(evaluations[task]), wall_time_s=wall))
    return fronts
