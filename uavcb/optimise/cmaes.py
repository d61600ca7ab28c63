"""CMA-ES per-task reference: maximise each task's scalarised reward from the start formation.

One ``cma.CMAEvolutionStrategy`` (Hansen's ``cma`` package, ask/tell) per task; the T tasks'
strategies go in lockstep, every generation's T populations scored in one env batch
(:class:`~uavcb.optimise.objective.BatchObjective`). Coordinates are searched unbounded and
mirrored into [0, 1], so a candidate is its mirrored point and C1-C4 hold; C5 is checked on every
candidate and the result is the best feasible one (a per-task *reference*, not a baseline).
:func:`cmaes_run` is the one CMA-ES loop, also run by the global search's restarts and polish.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cma
import numpy as np
import torch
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
from uavcb.optimise.starts import seed_candidates
from uavcb.validation import check_int, check_positive

__all__ = ["CMAESConfig", "cmaes_run", "cmaes_search"]


@dataclass(frozen=True, kw_only=True)
class CMAESConfig(SearchConfig):
    """CMA-ES (Hansen) from the start formation, bounds by mirroring into [0, 1]."""

    population: int | None = None
    """Offspring per generation lambda; None = cma's default 4 + floor(3 ln 4N)."""
    sigma0: float = 0.02
    """Initial step size in action units (1 = the box side; 0.02 = 2 m in x, y for L = 100 m)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.population is not None:
            check_int(self, "population", minimum=2)
        check_positive(self, "sigma0")
        if self.sigma0 > 1:
            raise ValueError(f"sigma0 must be in (0, 1] (action units), got {self.sigma0!r}")

    def lambda_for(self, dimension: int) -> int:
        """Offspring per generation for ``dimension`` decision variables."""
        if self.population is not None:
            return self.population
        return 4 + int(3 * math.log(dimension))


def _mirror(genotype: Array) -> Array:
    """Reflect unbounded coordinates into [0, 1] (period 2): identity inside the box."""
    folded = np.mod(genotype, 2.0)
    return 1.0 - np.abs(1.0 - folded)


def _torch_eigh(matrix: Array) -> tuple[Array, Array]:
    """Eigen-decomposition for cma through torch: it honours ``torch.set_num_threads``, whereas
    numpy's multithreaded BLAS ran cma's 64 x 64 ``eigh`` ~50x slower on a busy 2-core machine
    (measured)."""
    values, vectors = torch.linalg.eigh(torch.from_numpy(np.ascontiguousarray(matrix)))
    return values.numpy(), vectors.numpy()


def _cma_options(population: int, rng: np.random.Generator, stds: Array | None) -> dict[str, Any]:
    """cma options: ``population`` offspring, samples from ``rng`` (never numpy's global
    state), per-coordinate steps ``stds`` (if any), eigen-decompositions by torch, silent."""
    options = {
        "popsize": population,
        "seed": math.nan,
        "randn": lambda *shape: rng.standard_normal(shape),
        "CMA_eigenmethod": _torch_eigh,
        "verbose": -9,
        "verb_log": 0,
    }
    return options if stds is None else {**options, "CMA_stds": stds}


def cmaes_run(
    objective: BatchObjective,
    starts: Array,
    *,
    sigma0: float,
    population: int,
    generations: int,
    rngs: Sequence[np.random.Generator],
    record: Record,
    stds: Array | None = None,
    progress: bool = False,
) -> None:
    """One CMA-ES run per task, the T runs in lockstep, every generation one env batch.

    Each generation asks every strategy that has not met one of cma's own stopping rules for
    ``population`` genotypes, mirrors them into [0, 1] (the candidates), scores them in one batch,
    passes them to ``record`` and tells each strategy its losses (the negated rewards).

    Args:
        objective: the T tasks.
        starts: ``[T, 4N]`` initial means in [0, 1].
        sigma0: initial step size [action units] (1 = the box side).
        population: offspring per generation lambda.
        generations: generations at most (fewer if every strategy stops).
        rngs: T random streams; task t's samples come from ``rngs[t]``.
        record: called with each generation's candidates ``[B, 4N]``, task index and scores.
        stds: ``[4N]`` per-coordinate multipliers of ``sigma0`` (cma's ``CMA_stds``); None = 1.
        progress: show a progress bar over the generations.
    """
    strategies = [
        cma.CMAEvolutionStrategy(starts[task], sigma0, _cma_options(population, rng, stds))
        for task, rng in enumerate(rngs)
    ]
    for _ in tqdm(range(generations), desc="CMA-ES", disable=not progress, dynamic_ncols=True):
        active = [task for task, strategy in enumerate(strategies) if not strategy.stop()]
        if not active:
            break
        genotypes = np.stack([np.asarray(strategies[task].ask()) for task in active])
        candidates = _mirror(genotypes).reshape(len(active) * population, -1)
        index = np.repeat(np.asarray(active), population)
        evaluation = objective(candidates, index)
        record(candidates, index, evaluation)
        losses = -evaluation.reward.reshape(len(active), population)
        for row, task in enumerate(active):
            strategies[task].tell(list(genotypes[row]), losses[row].tolist())


def cmaes_search(
    objective: BatchObjective, config: CMAESConfig | None = None, progress: bool = False
) -> list[SearchResult]:
    """Maximise the scalarised reward of every task of ``objective`` with CMA-ES.

    The seed candidates (the start formation, then ``config.seed_formations``) are scored
    first; then one :func:`cmaes_run` from the start formation with step ``sigma0`` and
    ``lambda_for(4N)`` offspring, each task with its own random stream ``(seed, t)``, for the
    generations the rest of the budget holds.

    Returns:
        One :class:`~uavcb.optimise.common.SearchResult` per task, its best feasible candidate.
    """
    config = config or CMAESConfig()
    population = config.lambda_for(objective.dimension)
    generations = check_budget(config, population, separate_seeds=True)
    tic = time.perf_counter()
    start_count = objective.evaluations.copy()
    incumbent = Incumbent(objective.num_tasks, objective.dimension)
    seeds = seed_candidates(objective.tasks, objective.scenario, config.seed_formations)
    flat = seeds.reshape(-1, objective.dimension)
    index = np.repeat(np.arange(objective.num_tasks), seeds.shape[1])
    incumbent.update(flat, index, objective(flat, index))
    cmaes_run(
        objective,
        seeds[:, 0],
        sigma0=config.sigma0,
        population=population,
        generations=generations,
        rngs=task_rngs(config.seed, objective.num_tasks),
        record=incumbent.update,
        progress=progress,
    )
    wall = np.full(objective.num_tasks, (time.perf_counter() - tic) / objective.num_tasks)
    return incumbent.results("CMA-ES", objective.evaluations - start_count, wall)
