"""The global per-task reference: the best feasible candidate of a multi-start search.

Starts (stay, the geometric formations, compact clusters, random action vectors and any given
decisions), then CMA-ES restarted from the best distinct starts (IPOP), differential evolution
from a wide spread and a small-step CMA-ES polish of the incumbent, every stage scored by one
:class:`~uavcb.optimise.objective.BatchObjective`. This is what "the optimum" of a task means
in the studies: a *reference* (an optimiser's best per task), not a baseline (a fixed policy).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from uavcb.optimise.cmaes import cmaes_run
from uavcb.optimise.common import Incumbent, SearchConfig, SearchResult, task_rngs
from uavcb.optimise.de import de_run
from uavcb.optimise.objective import Array, BatchObjective, Evaluation, Index
from uavcb.optimise.starts import (
    CLUSTER_SHAPES,
    cluster_actions,
    seed_candidates,
    spread_population,
)
from uavcb.validation import check_int, check_positive, check_unit

__all__ = ["TINY_GLOBAL_SEARCH", "GlobalSearchConfig", "GlobalSearchResult", "global_search"]


@dataclass(frozen=True, kw_only=True)
class GlobalSearchConfig(SearchConfig):
    """Multi-start search: starts, restarting CMA-ES, wide DE, then a local polish.

    The budget (evaluations per task) is split: the starts first, then ``cmaes_share`` for
    CMA-ES restarted from the best ``restarts`` distinct starts with doubling populations (IPOP,
    Auger & Hansen 2005), ``de_share`` for differential evolution from a wide spread, and the
    rest for a small-step CMA-ES polish of the incumbent.
    """

    budget: int = 30_000
    """Candidate evaluations per task, every stage included."""
    seed_formations: tuple[str, ...] = ("laa", "raa")
    """Geometric formations among the starts."""
    cluster_shapes: tuple[str, ...] = CLUSTER_SHAPES
    """Cluster shapes among the starts (:data:`~uavcb.optimise.starts.CLUSTER_SHAPES`)."""
    cluster_spacings_wavelengths: tuple[float, ...] = (4.0, 4.5, 5.0, 5.5)
    """Element spacings of the clusters [wavelengths] (raised to d_min where below it)."""
    centre_fractions: tuple[float, ...] = (0.0, 0.1, 0.2, 0.35, 0.5)
    """Cluster centres: the start median moved this fraction of the way to the reference
    point (0 = the median)."""
    random_starts: int = 4
    """Uniformly random action vectors among the starts (random restarts)."""
    restarts: int = 4
    """CMA-ES runs, from the best this many distinct starts in order."""
    population: int = 16
    """Offspring of the first CMA-ES run; each restart doubles it (IPOP)."""
    step_m: float = 0.05
    """Initial CMA-ES step of the coordinates [m] (per axis, in metres whatever the box)."""
    weight_step: float = 0.05
    """Initial CMA-ES step of the excitation weights."""
    polish_step_m: float = 0.005
    """Initial step of the final polish [m] (the weights get ``weight_step`` scaled alike)."""
    cmaes_share: float = 0.6
    """Budget fraction of the restarting CMA-ES."""
    de_share: float = 0.15
    """Budget fraction of differential evolution."""
    de_population: int = 48
    """DE population size."""
    de_init_sigma: float = 0.3
    """Largest spread of DE's initial population around the best start [action units]."""
    gradient_steps: int = 300
    """Adam steps of the directivity shapes."""

    def __post_init__(self) -> None:
        super().__post_init__()
        unknown = [shape for shape in self.cluster_shapes if shape not in CLUSTER_SHAPES]
        if unknown:
            raise ValueError(f"cluster_shapes must name shapes of {CLUSTER_SHAPES}, got {unknown}")
        if not all(math.isfinite(s) and s > 0 for s in self.cluster_spacings_wavelengths):
            raise ValueError(
                f"cluster_spacings_wavelengths must be > 0, got {self.cluster_spacings_wavelengths}"
            )
        if not all(0 <= f <= 1 for f in self.centre_fractions) or not self.centre_fractions:
            raise ValueError(f"centre_fractions must lie in [0, 1], got {self.centre_fractions}")
        check_int(self, "random_starts", minimum=0)
        check_int(self, "restarts", "gradient_steps")
        check_int(self, "population", minimum=4)
        check_int(self, "de_population", minimum=5)
        check_positive(self, "step_m", "weight_step", "polish_step_m", "de_init_sigma")
        check_unit(self, "cmaes_share", "de_share")
        if self.cmaes_share + self.de_share >= 1:
            raise ValueError(
                f"cmaes_share + de_share must be < 1 (the rest polishes), got "
                f"{self.cmaes_share + self.de_share}"
            )

    @property
    def num_clusters(self) -> int:
        """Cluster starts per task."""
        return (
            len(self.cluster_shapes)
            * len(self.cluster_spacings_wavelengths)
            * len(self.centre_fractions)
        )


TINY_GLOBAL_SEARCH = GlobalSearchConfig(
    budget=800,
    cluster_spacings_wavelengths=(4.5,),
    centre_fractions=(0.0,),
    random_starts=1,
    restarts=2,
    population=8,
    de_population=8,
    gradient_steps=20,
)
"""The global search of the studies' tiny presets (seconds at N = 3; the test suite)."""


@dataclass(frozen=True)
class GlobalSearchResult(SearchResult):
    """The global search's :class:`~uavcb.optimise.common.SearchResult`, with its origin."""

    start: str
    """Label of the start whose descendants won (``stay``, ``laa``, a cluster, ``random 2``,
    or ``DE population`` when differential evolution found it)."""
    stage: str
    """The stage that found the winner: ``start``, ``CMA-ES run r``, ``DE`` or ``polish``."""


class _Provenance:
    """Per task the incumbent, and the start and stage it came from, updated with it."""

    def __init__(self, num_tasks: int, dimension: int) -> None:
        self.incumbent = Incumbent(num_tasks, dimension)
        self.start = [""] * num_tasks
        self.stage = [""] * num_tasks

    def update(
        self,
        candidates: Array,
        task_index: Index,
        evaluation: Evaluation,
        start: Sequence[str],
        stage: str,
    ) -> None:
        """Update the incumbent; a task it improves takes ``start[t]`` and ``stage``."""
        before = self.incumbent.actions.copy()
        self.incumbent.update(candidates, task_index, evaluation)
        for task in np.flatnonzero((self.incumbent.actions != before).any(axis=-1)).tolist():
            self.start[task], self.stage[task] = start[task], stage


def _coordinate_steps(objective: BatchObjective, step_m: float, weight_step: float) -> Array:
    """``[4N]`` per-coordinate CMA-ES steps in action units: ``step_m`` over each axis' span."""
    scenario = objective.scenario
    span = np.asarray(scenario.box_high) - np.asarray(scenario.box_low)
    per_agent = np.append(step_m / np.where(span > 0, span, 1.0), weight_step)
    return np.tile(per_agent, objective.num_agents)


def global_search(
    objective: BatchObjective,
    config: GlobalSearchConfig | None = None,
    progress: bool = False,
    initial: Mapping[str, Array] | None = None,
) -> list[GlobalSearchResult]:
    """The global per-task reference: the best feasible candidate of a multi-start search.

    1. Starts, scored in one batch: the start formation (stay), the geometric formations
       (LAA, RAA), the compact clusters of :func:`~uavcb.optimise.starts.cluster_actions`,
       ``random_starts`` uniformly random action vectors and the ``initial`` decisions.
    2. Restarting CMA-ES (:func:`~uavcb.optimise.cmaes.cmaes_run`) from the ``restarts`` best
       starts of each task in turn, steps ``step_m`` / ``weight_step``, run r with population
       ``population 2^r`` (IPOP), each run ``1 / restarts`` of the ``cmaes_share``.
    3. Differential evolution (:func:`~uavcb.optimise.de.de_run`, ``best1bin``, F dithered in
       [0.5, 1], CR = 0.9) whose initial population holds the ``de_population / 4`` starts
       ranked best and the best start spread by up to ``de_init_sigma``.
    4. A polish: one CMA-ES run from the incumbent with steps ``polish_step_m``, on what is
       left of the budget.

    Every candidate is checked for C5 (C1-C4 hold by construction); the incumbent is the best
    feasible one. Per task the result records which start its lineage began at and which stage
    found it. Task t draws every random number (random starts, CMA-ES, DE) from the stream
    ``(seed, t)``.

    Args:
        objective: the T tasks.
        config: starts, budget and settings.
        progress: show a progress bar over DE's tasks.
        initial: more starts, label -> ``[T, 4N]`` actions in [0, 1] (other methods' decisions,
            so that the reference is at least as good as each; the error-free reference when
            re-optimising under position errors).

    Returns:
        One :class:`GlobalSearchResult` per task.
    """
    config = config or GlobalSearchConfig()
    tic = time.perf_counter()
    start_count = objective.evaluations.copy()
    num_tasks, dimension = objective.num_tasks, objective.dimension
    tasks = np.arange(num_tasks)
    provenance = _Provenance(num_tasks, dimension)
    rngs = task_rngs(config.seed, num_tasks)
    clusters, cluster_labels = cluster_actions(
        objective.tasks,
        objective.scenario,
        shapes=config.cluster_shapes,
        spacings_wavelengths=config.cluster_spacings_wavelengths,
        centre_fractions=config.centre_fractions,
        gradient_steps=config.gradient_steps,
    )
    random = np.stack([rng.random((config.random_starts, dimension)) for rng in rngs])
    initial = initial or {}
    given = np.zeros((num_tasks, len(initial), dimension))
    for column, actions in enumerate(initial.values()):
        given[:, column] = actions
    starts = np.concatenate(
        (
            seed_candidates(objective.tasks, objective.scenario, config.seed_formations),
            clusters.flatten(start_dim=-2).numpy(),
            random,
            given,
        ),
        axis=1,
    )  # [T, S, 4N]
    labels = [
        "stay",
        *config.seed_formations,
        *cluster_labels,
        *(f"random {i}" for i in range(config.random_starts)),
        *initial,
    ]
    num_starts = starts.shape[1]
    if config.budget < num_starts + config.population:
        raise ValueError(
            f"budget must cover the {num_starts} starts and one CMA-ES generation, "
            f"got {config.budget}"
        )
    index = np.repeat(tasks, num_starts)
    evaluation = objective(starts.reshape(num_tasks * num_starts, -1), index)
    for column, label in enumerate(labels):  # one start at a time, to record its label
        rows = tasks * num_starts + column
        scored = Evaluation(*(values[rows] for values in evaluation))
        provenance.update(starts[:, column], tasks, scored, [label] * num_tasks, "start")
    score = np.where(evaluation.violated_pairs == 0, evaluation.reward, -np.inf)
    ranked = np.argsort(-score.reshape(num_tasks, num_starts), axis=-1, kind="stable")
    remaining = config.budget - num_starts

    steps = _coordinate_steps(objective, config.step_m, config.weight_step)
    chosen = ranked[:, : config.restarts]  # [T, R]
    runs = chosen.shape[1]
    cmaes_budget = int(remaining * config.cmaes_share) // runs
    for run in range(runs):
        population = config.population * 2**run
        cmaes_run(
            objective,
            starts[tasks, chosen[:, run]],
            sigma0=1.0,
            stds=steps,
            population=population,
            generations=max(cmaes_budget // population, 1),
            rngs=rngs,
            record=functools.partial(
                provenance.update,
                start=[labels[s] for s in chosen[:, run]],
                stage=f"CMA-ES run {run}" if runs > 1 else "CMA-ES run",
            ),
        )

    de_generations = int(remaining * config.de_share) // config.de_population
    if de_generations >= 1:
        best_first = np.take_along_axis(starts, ranked[..., None], axis=1)
        populations = np.stack(
            [
                spread_population(
                    best_first[task, : config.de_population // 4],
                    config.de_population,
                    config.de_init_sigma,
                    rngs[task],
                )
                for task in range(num_tasks)
            ]
        )
        de_run(
            objective,
            populations,
            generations=de_generations,
            strategy="best1bin",
            mutation=(0.5, 1.0),
            recombination=0.9,
            rngs=rngs,
            record=functools.partial(
                provenance.update, start=["DE population"] * num_tasks, stage="DE"
            ),
            progress=progress,
        )

    polish_budget = int(config.budget - (objective.evaluations - start_count).max())
    if polish_budget >= config.population:
        cmaes_run(
            objective,
            provenance.incumbent.actions.copy(),
            sigma0=1.0,
            stds=steps * config.polish_step_m / config.step_m,
            population=config.population,
            generations=polish_budget // config.population,
            rngs=rngs,
            record=functools.partial(
                provenance.update, start=list(provenance.start), stage="polish"
            ),
        )
    wall = np.full(num_tasks, (time.perf_counter() - tic) / num_tasks)
    results = provenance.incumbent.results("global", objective.evaluations - start_count, wall)
    return [
        GlobalSearchResult(
            **{f.name: getattr(result, f.name) for f in dataclasses.fields(result)},
            start=provenance.start[task],
            stage=provenance.stage[task],
        )
        for task, result in enumerate(results)
    ]
