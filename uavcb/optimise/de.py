"""Differential-evolution per-task reference (scipy): maximise each task's scalarised reward.

``scipy.optimize.differential_evolution`` with ``vectorized=True`` and ``updating='deferred'``
(each generation's population is one env batch), ``polish=False`` and ``tol=0`` (it runs the
whole budget unless the population collapses), from a given initial population. scipy's solver
has no ask/tell interface, so the tasks run one after the other. :func:`de_run` is the one DE
loop, run by :func:`de_search` (a population around the seed candidates) and by the global
search (a wide spread around its best starts). The result is the best feasible candidate ever
scored: a per-task *reference*, not a baseline.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution
from tqdm import tqdm

from uavcb.optimise.common import (
    Incumbent,
    Record,
    SearchConfig,
    SearchResult,
    check_budget,
    task_rngs,
)
from uavcb.optimise.objective import Array, BatchObjective
from uavcb.optimise.starts import seed_candidates, spread_population
from uavcb.validation import check_choice, check_int, check_positive, check_unit

__all__ = ["DEConfig", "de_run", "de_search"]

_STRATEGIES = ("best1bin", "best1exp", "rand1bin", "rand1exp", "currenttobest1bin")
"""scipy mutation strategies a :class:`DEConfig` may name."""


@dataclass(frozen=True, kw_only=True)
class DEConfig(SearchConfig):
    """Differential evolution (scipy) from a population around the start formation."""

    population: int = 64
    """Population size (the initial population is given, so scipy's multiplier is unused)."""
    init_sigma: float = 0.01
    """Largest spread of the initial population around the start formation [action units]
    (on 12 paper-scenario tasks at 1e5 evaluations, 0.01 gained 6 % more over staying than
    0.05: the optimum lies close to the start)."""
    strategy: str = "best1bin"
    """scipy mutation strategy."""
    mutation: tuple[float, float] = (0.5, 1.0)
    """Differential weight F, dithered per generation in this range (scipy's default)."""
    recombination: float = 0.9
    """Crossover probability CR (0.9 suits non-separable problems better than scipy's 0.7)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "population", minimum=5)
        check_positive(self, "init_sigma")
        check_choice(self, "strategy", _STRATEGIES)
        low, high = self.mutation
        if not (0 <= low <= high < 2):
            raise ValueError(
                f"mutation must be (low, high) with 0 <= low <= high < 2, got {low, high}"
            )
        check_unit(self, "recombination")


def de_run(
    objective: BatchObjective,
    populations: Array,
    *,
    generations: int,
    strategy: str,
    mutation: tuple[float, float],
    recombination: float,
    rngs: Sequence[np.random.Generator],
    record: Record,
    progress: bool = False,
) -> Array:
    """One scipy differential evolution per task, the tasks one after the other.

    Args:
        objective: the T tasks.
        populations: ``[T, P, 4N]`` each task's initial population in [0, 1] (its first
            generation, so these candidates are scored too).
        generations: generations per task, the initial population's included (>= 1).
        strategy: scipy mutation strategy (e.g. ``best1bin``).
        mutation: differential weight F, dithered per generation in ``(low, high)``.
        recombination: crossover probability CR.
        rngs: T random streams; task t's DE draws from ``rngs[t]``.
        record: called with each generation's candidates ``[P, 4N]``, task index and scores.
        progress: show a progress bar over the tasks.

    Returns:
        ``[T]`` wall time of each task's run [s].
    """
    bounds = [(0.0, 1.0)] * objective.dimension
    wall = np.zeros(objective.num_tasks)
    for task in tqdm(range(objective.num_tasks), desc="DE", disable=not progress):
        tic = time.perf_counter()

        def loss(x: Array, task: int = task) -> Array:
            candidates = np.clip(x.T, 0.0, 1.0)  # scipy keeps trials in bounds; guard rounding
            index = np.full(candidates.shape[0], task)
            evaluation = objective(candidates, index)
            record(candidates, index, evaluation)
            return -evaluation.reward

        differential_evolution(
            loss,
            bounds,
            strategy=strategy,
            maxiter=generations - 1,  # the initial population is the first generation
            init=populations[task],
            tol=0.0,
            mutation=mutation,
            recombination=recombination,
            seed=rngs[task],
            polish=False,
            updating="deferred",
            vectorized=True,
        )
        wall[task] = time.perf_counter() - tic
    return wall


def de_search(
    objective: BatchObjective, config: DEConfig | None = None, progress: bool = False
) -> list[SearchResult]:
    """Maximise the scalarised reward of every task with :func:`de_run`.

    Each task's initial population is its seed candidates (the start formation, then
    ``config.seed_formations``) and the start formation perturbed with spreads up to
    ``init_sigma`` (:func:`~uavcb.optimise.starts.spread_population`, from the task's random
    stream ``(seed, t)``, which then drives its DE); the seeds are scored in the first generation.

    Returns:
        One :class:`~uavcb.optimise.common.SearchResult` per task, its best feasible candidate.
    """
    config = config or DEConfig()
    generations = check_budget(config, config.population, separate_seeds=False)
    start_count = objective.evaluations.copy()
    incumbent = Incumbent(objective.num_tasks, objective.dimension)
    tic = time.perf_counter()
    seeds = seed_candidates(objective.tasks, objective.scenario, config.seed_formations)
    rngs = task_rngs(config.seed, objective.num_tasks)
    populations = np.stack(
        [
            spread_population(task_seeds, config.population, config.init_sigma, rng)
            for task_seeds, rng in zip(seeds, rngs, strict=True)
        ]
    )
    setup = (time.perf_counter() - tic) / objective.num_tasks
    wall = de_run(
        objective,
        populations,
        generations=generations,
        strategy=config.strategy,
        mutation=config.mutation,
        recombination=config.recombination,
        rngs=rngs,
        record=incumbent.update,
        progress=progress,
    )
    return incumbent.results("DE", objective.evaluations - start_count, setup + wall)
