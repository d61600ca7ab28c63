"""Per-task optimisation references (beyond the paper): solve each task directly.

The paper argues that optimising every task (UCBMOP, paper Eq. optimization_problem_1..6) is too
slow for the swarm's decision loop and that MADRL learns a good trade-off instead, but it never
measures how far the learned policies are from what per-task optimisation reaches. These
optimisers give that reference. One task has 4N decision variables, the action tensor ``[N, 4]``
in ``[0, 1]`` that the environment maps to ``x, y`` in ``[-L/2, L/2]``, ``z`` in
``[H_min, H_max]`` and ``I`` in ``[0, 1]``: the box and weight bounds C1-C4 hold by construction;
C5 (every pair at least d_min apart, up to the env's
:data:`~uavcb.env.features.SEPARATION_TOLERANCE_M`) is checked on every candidate.

* Single objective: maximise the scalarised reward the learners see, the mean over agents of the
  env's per-agent reward (paper Eq. 14, with its d_min penalty), by CMA-ES (the ``cma`` package,
  ask/tell; T tasks are T instances whose populations are stacked into one env batch) or by
  scipy's differential evolution (vectorised, deferred updating, no polishing; one task after
  the other, each population one env batch). The best *feasible* candidate ever evaluated is
  returned (:class:`SearchResult`).
* Bi-objective (paper Eq. optimization_problem_1: maximise the rate, minimise the total flight
  energy): NSGA-II (pymoo, ask/tell, T instances in one env batch) with C5 as
  ``N (N - 1) / 2`` inequality constraints; the Pareto front is the non-dominated set of every
  feasible candidate evaluated (:class:`ParetoFront`).

Every search starts from the start formation (every UAV stays where it is, energy 0, with uniform
excitation I = 1), which is feasible whenever the task's start respects d_min, and evaluates the
geometric formations named in ``seed_formations`` (LAA, RAA) before searching. Candidates are
scored in float64 by :class:`BatchObjective`, one :class:`~uavcb.env.UVAAEnv` batch per call.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import cma
import numpy as np
import torch
from numpy.typing import NDArray
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.evaluator import Evaluator
from pymoo.core.problem import Problem
from pymoo.core.termination import NoTermination
from pymoo.problems.static import StaticProblem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
from scipy.optimize import differential_evolution
from tqdm import tqdm

from uavcb.baselines.geometric import FORMATIONS, assign_slots
from uavcb.env.core import ACTION_DIM, EnvConfig, Task, UVAAEnv
from uavcb.env.features import SEPARATION_TOLERANCE_M
from uavcb.physics.array import pairwise_distances
from uavcb.scenario import Scenario
from uavcb.validation import check_choice, check_int, check_positive, check_unit

__all__ = [
    "check_formations",
    "SearchConfig",
    "CMAESConfig",
    "DEConfig",
    "NSGA2Config",
    "Evaluation",
    "BatchObjective",
    "SearchResult",
    "ParetoFront",
    "start_actions",
    "seed_actions",
    "cmaes_search",
    "de_search",
    "nsga2_front",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]
Index = NDArray[np.integer[Any]]
"""Integer index arrays (task of each candidate, evaluation counts)."""
_DTYPE = torch.float64
_DE_STRATEGIES = ("best1bin", "best1exp", "rand1bin", "rand1exp", "currenttobest1bin")


# ----------------------------------------------------------------------------- configs
def check_formations(config: object, name: str) -> None:
    """``config.name`` is a sequence of geometric formation names (``laa``, ``raa``)."""
    unknown = [value for value in getattr(config, name) if value not in FORMATIONS]
    if unknown:
        raise ValueError(f"{name} must name formations of {sorted(FORMATIONS)}, got {unknown}")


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
        check_choice(self, "strategy", _DE_STRATEGIES)
        low, high = self.mutation
        if not (0 <= low <= high < 2):
            raise ValueError(
                f"mutation must be (low, high) with 0 <= low <= high < 2, got {low, high}"
            )
        check_unit(self, "recombination")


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


def _check_budget(config: SearchConfig, population: int, separate_seeds: bool) -> int:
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


# ----------------------------------------------------------------------------- scoring
class Evaluation(NamedTuple):
    """Outcome of B candidates (float64 numpy arrays)."""

    reward: Array
    """``[B]`` mean over agents of the per-agent reward (paper Eq. 14, d_min penalty included)."""
    rate_bps: Array
    """``[B]`` transmission rate to the task's BS [bit/s]."""
    total_energy_j: Array
    """``[B]`` flight energy of the swarm [J]."""
    gain: Array
    """``[B]`` linear array gain toward the BS."""
    violated_pairs: Array
    """``[B]`` pairs closer than d_min minus the separation tolerance (C5 holds iff 0)."""
    separations_m: Array
    """``[B, N (N - 1) / 2]`` distance of every pair i < j [m]."""


class BatchObjective:
    """Scores candidate actions of T fixed tasks, any number per task, in one env batch.

    Args:
        tasks: T tasks, tensors ``[T, N, 3]``, ``[T, N]``, ``[T, 3]`` (metres).
        scenario: the physical scenario; ``None`` = the paper's.
        env_config: reward and observation settings of the env; ``None`` = the default.
        device: torch device of the env.

    Candidates are flat action vectors ``[B, 4N]`` (agent-major: ``x_1, y_1, z_1, I_1, x_2,
    ...``) in ``[0, 1]``, each with the index of its task.
    """

    def __init__(
        self,
        tasks: Task,
        scenario: Scenario | None = None,
        env_config: EnvConfig | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.scenario = Scenario() if scenario is None else scenario
        self.env_config = EnvConfig() if env_config is None else env_config
        self.device = torch.device(device)
        self.tasks = Task(*(torch.as_tensor(t, dtype=_DTYPE, device=self.device) for t in tasks))
        if self.tasks.start_positions.ndim != 3:
            raise ValueError(
                "tasks must be batched: start_positions [T, N, 3], got shape "
                f"{tuple(self.tasks.start_positions.shape)}"
            )
        self.num_tasks, self.num_agents = self.tasks.start_positions.shape[:2]
        if self.num_agents != self.scenario.num_uavs:
            raise ValueError(
                f"tasks have {self.num_agents} UAVs but the scenario has num_uavs="
                f"{self.scenario.num_uavs}"
            )
        self.dimension = ACTION_DIM * self.num_agents
        self.evaluations = np.zeros(self.num_tasks, dtype=np.int64)
        """``[T]`` candidates scored so far per task."""
        self._pairs = torch.triu_indices(self.num_agents, self.num_agents, offset=1)
        self._envs: dict[int, UVAAEnv] = {}

    def _env(self, batch: int) -> UVAAEnv:
        if batch not in self._envs:
            self._envs[batch] = UVAAEnv(
                self.scenario,
                num_envs=batch,
                device=self.device,
                dtype=_DTYPE,
                config=self.env_config,
                seed=0,
            )
        return self._envs[batch]

    def __call__(self, candidates: Array, task_index: Sequence[int] | Index) -> Evaluation:
        """Fly every candidate from its task's start and score it.

        Args:
            candidates: ``[B, 4N]`` actions in ``[0, 1]``.
            task_index: ``[B]`` index in ``[0, T)`` of each candidate's task.

        Raises:
            ValueError: candidates of the wrong shape, non-finite or outside ``[0, 1]``.
        """
        candidates = np.asarray(candidates, dtype=np.float64)
        index = np.asarray(task_index, dtype=np.int64)
        if candidates.ndim != 2 or candidates.shape != (index.size, self.dimension):
            raise ValueError(
                f"candidates must have shape ({index.size}, {self.dimension}), "
                f"got {candidates.shape}"
            )
        if not (np.isfinite(candidates).all() and candidates.min() >= 0 and candidates.max() <= 1):
            raise ValueError("candidates must be finite and lie in [0, 1]")
        rows = torch.as_tensor(index, device=self.device)
        env = self._env(index.size)
        env.reset(task=Task(*(tensor[rows] for tensor in self.tasks)))
        actions = torch.as_tensor(candidates, device=self.device).unflatten(
            -1, (self.num_agents, ACTION_DIM)
        )
        result = env.step(actions)
        np.add.at(self.evaluations, index, 1)
        info = result.info
        separations = pairwise_distances(info["positions"])[:, self._pairs[0], self._pairs[1]]
        return Evaluation(
            *(
                tensor.cpu().numpy()
                for tensor in (
                    result.reward.mean(dim=-1),
                    info["rate_bps"],
                    info["total_energy_j"],
                    info["gain"],
                    info["violated_pairs"],
                    separations,
                )
            )
        )


# ----------------------------------------------------------------------------- seeds
def _uniform_actions(positions: torch.Tensor, scenario: Scenario) -> torch.Tensor:
    """``[..., N, 4]`` actions flying to ``positions [..., N, 3]`` [m] with weight I = 1."""
    low = torch.tensor(scenario.box_low, dtype=_DTYPE)
    span = torch.tensor(scenario.box_high, dtype=_DTYPE) - low
    scaled = ((positions.to(_DTYPE) - low) / torch.where(span > 0, span, 1.0)).clamp(0.0, 1.0)
    return torch.cat((scaled, torch.ones_like(scaled[..., :1])), dim=-1)


def start_actions(tasks: Task, scenario: Scenario) -> torch.Tensor:
    """``[T, N, 4]`` float64 actions keeping every UAV where it is, with weight I = 1.

    Flying nowhere costs no energy, so this is feasible whenever the start respects d_min.
    """
    return _uniform_actions(torch.as_tensor(tasks.start_positions), scenario)


def seed_actions(
    tasks: Task, scenario: Scenario, formations: Sequence[str] = ("laa",)
) -> torch.Tensor:
    """``[T, 1 + F, N, 4]`` float64: the start formation, then each geometric formation.

    A formation's slots are assigned to the UAVs by minimum total flight energy
    (:func:`~uavcb.baselines.geometric.assign_slots`, as the LAA / RAA baselines), uniformly
    excited.
    """
    starts = torch.as_tensor(tasks.start_positions, dtype=_DTYPE)
    flight = scenario.uav.flight_kwargs()
    candidates = [start_actions(tasks, scenario)]
    for name in formations:
        slots = FORMATIONS[name](scenario, dtype=_DTYPE)
        targets = torch.stack([assign_slots(start, slots, **flight) for start in starts])
        candidates.append(_uniform_actions(targets, scenario))
    return torch.stack(candidates, dim=1)


def _seed_candidates(objective: BatchObjective, config: SearchConfig) -> Array:
    """``[T, S, 4N]`` seed candidates of every task (the start formation first)."""
    seeds = seed_actions(objective.tasks, objective.scenario, config.seed_formations)
    return seeds.flatten(start_dim=-2).cpu().numpy()


def _spread_population(seeds: Array, size: int, sigma: float, rng: np.random.Generator) -> Array:
    """``[size, D]``: the seeds, then the first seed perturbed by Gaussian noise whose standard
    deviation grows linearly from 0 to ``sigma`` over the members, clipped to [0, 1]."""
    extra = max(size - seeds.shape[0], 0)
    scales = np.linspace(sigma / max(extra, 1), sigma, extra)[:, None]
    noise = scales * rng.standard_normal((extra, seeds.shape[1]))
    return np.concatenate((seeds, np.clip(seeds[0] + noise, 0.0, 1.0)))[:size]


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class SearchResult:
    """The best feasible candidate a single-objective search found for one task."""

    method: str
    """``CMA-ES`` or ``DE``."""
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


class _Incumbent:
    """Per task the best candidate so far: feasible before infeasible, then highest reward."""

    def __init__(self, num_tasks: int, dimension: int) -> None:
        self.feasible = np.zeros(num_tasks, dtype=bool)
        self.reward = np.full(num_tasks, -np.inf)
        self.actions = np.zeros((num_tasks, dimension))
        self.outcome = np.zeros((num_tasks, 4))  # rate, energy, gain, violated pairs

    def update(self, candidates: Array, task_index: Index, evaluation: Evaluation) -> None:
        """Keep each task's best of ``candidates [B, D]`` if it beats the incumbent."""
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


def _evaluate_seeds(
    objective: BatchObjective, config: SearchConfig, incumbent: _Incumbent
) -> Array:
    """Score every task's seed candidates; returns them ``[T, S, D]``."""
    seeds = _seed_candidates(objective, config)
    num_tasks, num_seeds = seeds.shape[:2]
    flat = seeds.reshape(num_tasks * num_seeds, -1)
    index = np.repeat(np.arange(num_tasks), num_seeds)
    incumbent.update(flat, index, objective(flat, index))
    return seeds


def _task_rng(config: SearchConfig, task: int) -> np.random.Generator:
    return np.random.default_rng((config.seed, task))


# ----------------------------------------------------------------------------- CMA-ES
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


def cmaes_search(
    objective: BatchObjective, config: CMAESConfig | None = None, progress: bool = False
) -> list[SearchResult]:
    """Maximise the scalarised reward of every task of ``objective`` with CMA-ES.

    One ``cma.CMAEvolutionStrategy`` per task, started at the start formation with step
    ``sigma0``, each with its own random stream; every generation the T populations are scored
    in one env batch. Coordinates are searched unbounded and mirrored into [0, 1] (a candidate is
    its mirrored point, so C1-C4 hold). A strategy that meets one of cma's own stopping rules
    before the budget stops there.

    Returns:
        One :class:`SearchResult` per task.
    """
    config = config or CMAESConfig()
    tic = time.perf_counter()
    start_count = objective.evaluations.copy()
    incumbent = _Incumbent(objective.num_tasks, objective.dimension)
    seeds = _evaluate_seeds(objective, config, incumbent)
    population = config.lambda_for(objective.dimension)
    generations = _check_budget(config, population, separate_seeds=True)
    strategies = []
    for task in range(objective.num_tasks):
        rng = _task_rng(config, task)
        options = {
            "popsize": population,
            "seed": math.nan,  # sampling uses `randn` below, never numpy's global state
            "randn": lambda *shape, rng=rng: rng.standard_normal(shape),
            "CMA_eigenmethod": _torch_eigh,
            "verbose": -9,
            "verb_log": 0,
        }
        strategies.append(cma.CMAEvolutionStrategy(seeds[task, 0], config.sigma0, options))
    for _ in tqdm(range(generations), desc="CMA-ES", disable=not progress, dynamic_ncols=True):
        active = [task for task, strategy in enumerate(strategies) if not strategy.stop()]
        if not active:
            break
        genotypes = np.stack([np.asarray(strategies[task].ask()) for task in active])
        candidates = _mirror(genotypes).reshape(len(active) * population, -1)
        index = np.repeat(np.asarray(active), population)
        evaluation = objective(candidates, index)
        incumbent.update(candidates, index, evaluation)
        losses = -evaluation.reward.reshape(len(active), population)
        for row, task in enumerate(active):
            strategies[task].tell(list(genotypes[row]), losses[row].tolist())
    wall = np.full(objective.num_tasks, (time.perf_counter() - tic) / objective.num_tasks)
    return incumbent.results("CMA-ES", objective.evaluations - start_count, wall)


# ----------------------------------------------------------------------------- DE
def de_search(
    objective: BatchObjective, config: DEConfig | None = None, progress: bool = False
) -> list[SearchResult]:
    """Maximise the scalarised reward of every task with scipy's differential evolution.

    ``scipy.optimize.differential_evolution`` with ``vectorized=True``, ``updating='deferred'``
    (each generation's population is one env batch), ``polish=False`` and ``tol=0`` (it runs
    the whole budget unless the population collapses). The initial population is the seeds and
    the start formation perturbed with spreads up to ``init_sigma`` (so the seeds are scored in
    the first generation). Tasks run one after the other (scipy's solver has no ask/tell
    interface).

    Returns:
        One :class:`SearchResult` per task.
    """
    config = config or DEConfig()
    generations = _check_budget(config, config.population, separate_seeds=False)
    start_count = objective.evaluations.copy()
    incumbent = _Incumbent(objective.num_tasks, objective.dimension)
    tic = time.perf_counter()
    seeds = _seed_candidates(objective, config)
    wall = np.full(objective.num_tasks, (time.perf_counter() - tic) / objective.num_tasks)
    bounds = [(0.0, 1.0)] * objective.dimension
    for task in tqdm(range(objective.num_tasks), desc="DE", disable=not progress):
        tic = time.perf_counter()
        rng = _task_rng(config, task)
        init = _spread_population(seeds[task], config.population, config.init_sigma, rng)

        def loss(x: Array, task: int = task) -> Array:
            candidates = np.clip(x.T, 0.0, 1.0)  # scipy keeps trials in bounds; guard rounding
            index = np.full(candidates.shape[0], task)
            evaluation = objective(candidates, index)
            incumbent.update(candidates, index, evaluation)
            return -evaluation.reward

        differential_evolution(
            loss,
            bounds,
            strategy=config.strategy,
            maxiter=generations - 1,  # the initial population is the first generation
            init=init,
            tol=0.0,
            mutation=config.mutation,
            recombination=config.recombination,
            seed=rng,
            polish=False,
            updating="deferred",
            vectorized=True,
        )
        wall[task] += time.perf_counter() - tic
    return incumbent.results("DE", objective.evaluations - start_count, wall)


# ----------------------------------------------------------------------------- NSGA-II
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
    generations = _check_budget(config, population, separate_seeds=False)
    num_tasks = objective.num_tasks
    pairs = objective.num_agents * (objective.num_agents - 1) // 2
    problem = Problem(n_var=objective.dimension, n_obj=2, n_ieq_constr=pairs, xl=0.0, xu=1.0)
    seeds = _seed_candidates(objective, config)
    if initial is not None:
        seeds = np.concatenate((seeds, np.asarray(initial, dtype=np.float64)), axis=1)
    if seeds.shape[1] > population:
        raise ValueError(
            f"population must hold the {seeds.shape[1]} seed candidates, got {population}"
        )
    algorithms = []
    for task in range(num_tasks):
        rng = _task_rng(config, task)
        init = _spread_population(seeds[task], population, config.init_sigma, rng)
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
