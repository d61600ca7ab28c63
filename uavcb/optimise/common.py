"""Bookkeeping every per-task reference shares: the base config, budgets, per-task random
streams, the feasible incumbent and :class:`SearchResult`.

A reference is an optimiser's best per task (:mod:`uavcb.optimise`), not a baseline (a fixed
policy): each solver keeps, per task, the best *feasible* candidate it ever scored.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from uavcb.baselines.geometric import check_formations
from uavcb.env.core import ACTION_DIM
from uavcb.optimise.objective import Array, Evaluation, Index
from uavcb.validation import check_int

__all__ = [
    "Incumbent",
    "Record",
    "SearchConfig",
    "SearchResult",
    "check_budget",
    "task_rngs",
]

logger = logging.getLogger(__name__)

Record = Callable[[Array, Index, Evaluation], None]
"""What a solver calls with every batch it scores: candidates ``[B, 4N]``, their task index
``[B]`` and their :class:`~uavcb.optimise.objective.Evaluation`."""


@dataclass(frozen=True, kw_only=True)
class SearchConfig:
    """What every per-task search shares: budget, seed and the formations tried first."""

    budget: int = 20_000
    """Candidate evaluations per task, the seed formations included."""
    seed: int = 0
    """Seed of the search's random numbers (task t uses the stream ``(seed, t)``)."""
    seed_formations: tuple[str, ...] = ("laa",)
    """Geometric formations (``laa``, ``raa``) evaluated with the start formation first."""

    def __post_init__(self) -> None:
        check_int(self, "budget")
        check_int(self, "seed", minimum=0)
        check_formations(self, "seed_formations")

    @property
    def num_seeds(self) -> int:
        """Seed candidates: the start formation and the formations."""
        return 1 + len(self.seed_formations)


def check_budget(config: SearchConfig, population: int, separate_seeds: bool) -> int:
    """Generations of ``population`` that fit the budget, after the seed candidates if they are
    scored apart from the populations; at least one, else a one-line error."""
    seeds = config.num_seeds if separate_seeds else 0
    generations = (config.budget - seeds) // population
    if generations < 1:
        raise ValueError(
            f"budget must cover {seeds} seed candidates and one generation of {population}, "
            f"got {config.budget}"
        )
    return generations


@dataclass(frozen=True)
class SearchResult:
    """The best feasible candidate a single-objective search found for one task."""

    method: str
    """``CMA-ES``, ``DE`` or ``global``."""
    actions: Array
    """``[N, 4]`` actions in [0, 1] (float64)."""
    reward: float
    """Mean over agents of the per-agent reward."""
    rate_bps: float
    """Transmission rate [bit/s]."""
    total_energy_j: float
    """Flight energy of the swarm [J]."""
    gain: float
    """Linear array gain toward the BS."""
    violated_pairs: int
    """Pairs closer than d_min (0 when ``feasible``)."""
    feasible: bool
    """C5 holds (C1-C4 always do); False only if no feasible candidate was ever evaluated
    (a start that already violates d_min, and none found): then the best penalised one."""
    evaluations: int
    """Candidates scored for this task."""
    wall_time_s: float
    """Wall time of the search per task [s] (a batched search's time divided by T)."""


class Incumbent:
    """Per task the best candidate so far: feasible before infeasible, then highest reward.

    Holds ``feasible [T]``, ``reward [T]``, ``actions [T, 4N]`` and ``outcome [T, 4]`` (rate
    [bit/s], flight energy [J], gain, violated pairs) of each task's incumbent.
    """

    def __init__(self, num_tasks: int, dimension: int) -> None:
        self.feasible = np.zeros(num_tasks, dtype=bool)
        self.reward = np.full(num_tasks, -np.inf)
        self.actions = np.zeros((num_tasks, dimension))
        self.outcome = np.zeros((num_tasks, 4))

    def update(self, candidates: Array, task_index: Index, evaluation: Evaluation) -> None:
        """Keep each task's best of ``candidates [B, 4N]`` (tasks ``task_index [B]``) if it
        beats the incumbent (a :data:`Record`)."""
        feasible = evaluation.violated_pairs == 0
        order = np.lexsort((evaluation.reward, feasible, task_index))
        last = np.append(task_index[order][1:] != task_index[order][:-1], True)
        best = order[last]  # per task present: feasible first, then the highest reward
        tasks = task_index[best]
        better = (feasible[best] & ~self.feasible[tasks]) | (
            (feasible[best] == self.feasible[tasks])
            & (evaluation.reward[best] > self.reward[tasks])
        )
        rows, tasks = best[better], tasks[better]
        self.feasible[tasks] = feasible[rows]
        self.reward[tasks] = evaluation.reward[rows]
        self.actions[tasks] = candidates[rows]
        self.outcome[tasks] = np.stack(
            (
                evaluation.rate_bps[rows],
                evaluation.total_energy_j[rows],
                evaluation.gain[rows],
                evaluation.violated_pairs[rows],
            ),
            axis=-1,
        )

    def results(self, method: str, evaluations: Index, wall_time_s: Array) -> list[SearchResult]:
        """One :class:`SearchResult` per task, given its ``evaluations [T]`` and ``wall_time_s
        [T]``; warns of tasks without a feasible candidate."""
        infeasible = np.flatnonzero(~self.feasible)
        if infeasible.size:
            logger.warning(
                "%s found no candidate respecting d_min for task(s) %s", method, infeasible.tolist()
            )
        return [
            SearchResult(
                method=method,
                actions=self.actions[t].reshape(-1, ACTION_DIM).copy(),
                reward=float(self.reward[t]),
                rate_bps=float(self.outcome[t, 0]),
                total_energy_j=float(self.outcome[t, 1]),
                gain=float(self.outcome[t, 2]),
                violated_pairs=int(self.outcome[t, 3]),
                feasible=bool(self.feasible[t]),
                evaluations=int(evaluations[t]),
                wall_time_s=float(wall_time_s[t]),
            )
            for t in range(self.reward.size)
        ]


def task_rngs(seed: int, num_tasks: int) -> list[np.random.Generator]:
    """One random stream per task, task t's from the seed sequence ``(seed, t)``."""
    return [np.random.default_rng((seed, task)) for task in range(num_tasks)]
