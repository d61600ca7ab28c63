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

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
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
from uavcb.env.actions import ActionMap
from uavcb.env.core import ACTION_DIM, EnvConfig, Task, UVAAEnv
from uavcb.env.features import SEPARATION_TOLERANCE_M
from uavcb.physics.array import array_gain, direction_to, pairwise_distances
from uavcb.physics.position import expected_gain_position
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
    "CLUSTER_SHAPES",
    "GlobalSearchConfig",
    "GlobalSearchResult",
    "cluster_actions",
    "directivity_shape",
    "global_search",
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
        env_config: reward and observation settings of the env; ``None`` = the default. Its
            action mode is replaced by ``absolute``: the decision variables are the formation.
        device: torch device of the env.

    Candidates are flat absolute action vectors ``[B, 4N]`` (agent-major: ``x_1, y_1, z_1,
    I_1, x_2, ...``) in ``[0, 1]`` (the target formation mapped onto the flight box, paper
    Eq. 11, whatever mode a learner acts in), each with the index of its task.
    """

    def __init__(
        self,
        tasks: Task,
        scenario: Scenario | None = None,
        env_config: EnvConfig | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.scenario = Scenario() if scenario is None else scenario
        env_config = EnvConfig() if env_config is None else env_config
        self.env_config = dataclasses.replace(env_config, action_mode="absolute")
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
        reward, rate, gain = result.reward.mean(dim=-1), info["rate_bps"], info["gain"]
        if self.scenario.position_error_std_m > 0:
            reward, rate, gain = self._under_position_error(
                reward, rate, gain, info, self.tasks.bs_position[rows]
            )
        return Evaluation(
            *(
                tensor.cpu().numpy()
                for tensor in (
                    reward,
                    rate,
                    info["total_energy_j"],
                    gain,
                    info["violated_pairs"],
                    separations,
                )
            )
        )

    def _under_position_error(
        self,
        reward: torch.Tensor,
        rate: torch.Tensor,
        gain: torch.Tensor,
        info: dict[str, torch.Tensor],
        bs_position: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``[B]`` expected reward, rate and gain under the scenario's hover error.

        The gain becomes its closed form :func:`~uavcb.physics.position.expected_gain_position`
        ``G_e``; the reward is linear in the gain (``w_1 G / N``, paper Eq. 14), so it moves by
        ``w_1 (G_e - G) / N``; the energy and distance terms stay at the nominal positions (the
        error is zero-mean and the UAVs fly to the nominal ones). The rate is the rate at
        ``G_e``: ``B log2(1 + snr G_e / G)`` with the nominal ``snr = 2^(R / B) - 1`` (an upper
        bound of the expected rate, by Jensen)."""
        scenario, positions = self.scenario, info["positions"]
        theta, phi, _ = direction_to(positions.mean(dim=-2), bs_position)
        expected = expected_gain_position(
            positions,
            info["weights"],
            theta,
            phi,
            scenario.channel.wavelength,
            scenario.position_error_std_m,
            scenario.position_sync,  # type: ignore[arg-type]  # validated by the Scenario
            scenario.channel.efficiency,
        )
        weight = self.env_config.reward.weights[0]
        bandwidth = scenario.channel.bandwidth_hz
        snr_per_gain = torch.expm1(rate / bandwidth * math.log(2.0)) / gain.clamp_min(1e-300)
        return (
            reward + weight * (expected - gain) / self.num_agents,
            bandwidth * torch.log2(1.0 + snr_per_gain * expected),
            expected,
        )


# ----------------------------------------------------------------------------- seeds
def _uniform_actions(positions: torch.Tensor, scenario: Scenario) -> torch.Tensor:
    """``[..., N, 4]`` actions flying to ``positions [..., N, 3]`` [m] with weight I = 1."""
    positions = positions.to(_DTYPE)
    return ActionMap(scenario).actions(positions, torch.ones_like(positions[..., 0]))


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


def _cma_options(population: int, rng: np.random.Generator, **extra: Any) -> dict[str, Any]:
    """cma options: ``population`` offspring, samples from ``rng`` (never numpy's global
    state), eigen-decompositions by torch, silent."""
    return {
        "popsize": population,
        "seed": math.nan,
        "randn": lambda *shape: rng.standard_normal(shape),
        "CMA_eigenmethod": _torch_eigh,
        "verbose": -9,
        "verb_log": 0,
        **extra,
    }


def _cma_generation(
    strategies: Sequence[cma.CMAEvolutionStrategy],
    objective: BatchObjective,
    population: int,
    record: Callable[[Array, Index, Evaluation], None],
) -> bool:
    """One generation of every task's strategy that has not stopped (task t = strategy t),
    the populations scored in one env batch and passed to ``record``; False if all stopped."""
    active = [task for task, strategy in enumerate(strategies) if not strategy.stop()]
    if not active:
        return False
    genotypes = np.stack([np.asarray(strategies[task].ask()) for task in active])
    candidates = _mirror(genotypes).reshape(len(active) * population, -1)
    index = np.repeat(np.asarray(active), population)
    evaluation = objective(candidates, index)
    record(candidates, index, evaluation)
    losses = -evaluation.reward.reshape(len(active), population)
    for row, task in enumerate(active):
        strategies[task].tell(list(genotypes[row]), losses[row].tolist())
    return True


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
    strategies = [
        cma.CMAEvolutionStrategy(
            seeds[task, 0], config.sigma0, _cma_options(population, _task_rng(config, task))
        )
        for task in range(objective.num_tasks)
    ]
    for _ in tqdm(range(generations), desc="CMA-ES", disable=not progress, dynamic_ncols=True):
        if not _cma_generation(strategies, objective, population, incumbent.update):
            break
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


# ----------------------------------------------------------------------------- global search
CLUSTER_SHAPES = ("endfire", "broadside", "plane", "lattice", "directivity")
"""Compact cluster shapes of the global search's starts, in the frame of the BS direction:
``endfire`` (a line toward the BS), ``broadside`` (a horizontal line across it), ``plane``
(the most square vertical grid facing the BS), ``lattice`` (the most cubic 3-D grid) and
``directivity`` (the lattice moved by gradient ascent on the exact directivity toward the BS,
:func:`directivity_shape`)."""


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
    """Cluster shapes among the starts (:data:`CLUSTER_SHAPES`)."""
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


def _shape_grid(num_uavs: int, dims: int) -> torch.Tensor:
    """``[N, 3]`` the first N points of the most cubic (dims = 3) or square (dims = 2, in the
    first two axes) integer grid, centred, unit pitch."""
    side = math.ceil(num_uavs ** (1.0 / dims) - 1e-9)
    axes = [torch.arange(side, dtype=_DTYPE)] * dims + [torch.zeros(1, dtype=_DTYPE)] * (3 - dims)
    points = torch.cartesian_prod(*axes)[:num_uavs]
    return points - points.mean(dim=0)


def _canonical_shape(shape: str, num_uavs: int) -> torch.Tensor:
    """``[N, 3]`` unit-pitch points in the BS frame (axis 0 toward the BS, 1 across, 2 up)."""
    line = torch.arange(num_uavs, dtype=_DTYPE) - (num_uavs - 1) / 2
    zero = torch.zeros_like(line)
    if shape == "endfire":
        return torch.stack((line, zero, zero), dim=-1)
    if shape == "broadside":
        return torch.stack((zero, line, zero), dim=-1)
    if shape == "plane":
        return _shape_grid(num_uavs, 2)[:, [2, 0, 1]]  # (across, up) grid facing the BS
    return _shape_grid(num_uavs, 3)


def directivity_shape(
    slots: torch.Tensor,
    theta: torch.Tensor,
    phi: torch.Tensor,
    scenario: Scenario,
    steps: int,
    learning_rate_m: float = 0.01,
) -> torch.Tensor:
    """Slots moved by gradient ascent on the exact gain toward (theta, phi), then scaled so that
    every pair is at least d_min apart.

    Adam on ``-log G(x) + 10 sum_pairs relu(d_min (1 + 1e-3) - d_ij)^2 / d_min^2`` over the
    positions ``x`` (uniform weights; :func:`uavcb.physics.array_gain`): the negative
    ``cos(dPsi) sinc(k d)`` cross terms of ``I^T S I`` at spacings of a few wavelengths raise
    ``G / N`` above 1. The result is scaled about its centroid by
    ``max(1, d_min (1 + 1e-6) / min_ij d_ij)`` (scaling keeps the shape and makes C5 exact).

    Args:
        slots: ``[T, N, 3]`` initial positions [m].
        theta, phi: ``[T]`` BS direction [rad].
        scenario: wavelength and d_min.
        steps: Adam steps.
        learning_rate_m: Adam's step size [m].

    Returns:
        ``[T, N, 3]`` positions [m], every pair >= d_min apart.
    """
    d_min = scenario.d_min_m
    positions = slots.clone().requires_grad_(True)
    weights = torch.ones(slots.shape[:-1], dtype=slots.dtype)
    optimiser = torch.optim.Adam([positions], lr=learning_rate_m)
    upper = torch.triu(torch.ones(slots.shape[-2], slots.shape[-2], dtype=torch.bool), 1)
    for _ in range(steps):
        optimiser.zero_grad()
        gain = array_gain(positions, weights, theta, phi, scenario.channel.wavelength)
        distance = pairwise_distances(positions)[:, upper]
        crowding = torch.relu(d_min * (1 + 1e-3) - distance).square().sum(dim=-1) / d_min**2
        (10.0 * crowding - gain.log()).sum().backward()
        optimiser.step()
    with torch.no_grad():
        centre = positions.mean(dim=-2, keepdim=True)
        closest = pairwise_distances(positions)[:, upper].amin(dim=-1)
        scale = (d_min * (1 + 1e-6) / closest).clamp_min(1.0)[:, None, None]
        return centre + scale * (positions - centre)


def cluster_actions(
    tasks: Task, scenario: Scenario, config: GlobalSearchConfig
) -> tuple[torch.Tensor, list[str]]:
    """``[T, C, N, 4]`` float64 actions of the compact clusters, and their C labels.

    Each cluster is a shape of :data:`CLUSTER_SHAPES` at a spacing (``s lambda``, at least
    d_min), turned to the BS azimuth seen from the start median, centred at the start median
    (x, y, z) moved ``fraction`` of the way toward the reference point, clipped to the box,
    uniformly excited, slots assigned by minimum flight energy (Hungarian, as LAA / RAA).
    """
    starts = torch.as_tensor(tasks.start_positions, dtype=_DTYPE)
    bs = torch.as_tensor(tasks.bs_position, dtype=_DTYPE)
    median = starts.median(dim=-2).values  # [T, 3]
    low, high = (torch.tensor(b, dtype=_DTYPE) for b in (scenario.box_low, scenario.box_high))
    reference = torch.minimum(torch.maximum(bs, low), high)
    azimuth = torch.atan2(bs[:, 1] - median[:, 1], bs[:, 0] - median[:, 0])
    cos, sin = torch.cos(azimuth), torch.sin(azimuth)
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    rotation = torch.stack(  # [T, 3, 3]: BS frame -> world frame
        (
            torch.stack((cos, -sin, zero), -1),
            torch.stack((sin, cos, zero), -1),
            torch.stack((zero, zero, one), -1),
        ),
        dim=-2,
    )
    flight = scenario.uav.flight_kwargs()
    wavelength = scenario.channel.wavelength
    candidates, labels = [], []
    for shape in config.cluster_shapes:
        base = _canonical_shape("lattice" if shape == "directivity" else shape, scenario.num_uavs)
        for spacing_wl in config.cluster_spacings_wavelengths:
            spacing = max(spacing_wl * wavelength, scenario.d_min_m * (1 + 1e-6))
            local = torch.einsum("tij,nj->tni", rotation, base * spacing)
            if shape == "directivity":
                theta, phi, _ = direction_to(median, bs)
                local = directivity_shape(local, theta, phi, scenario, config.gradient_steps)
            for fraction in config.centre_fractions:
                centre = median + fraction * (reference - median)
                slots = (centre[:, None] + local - local.mean(dim=-2, keepdim=True)).clamp(
                    low, high
                )
                targets = torch.stack(
                    [assign_slots(s, t, **flight) for s, t in zip(starts, slots, strict=True)]
                )
                candidates.append(_uniform_actions(targets, scenario))
                labels.append(f"{shape} {spacing_wl:g} lambda, centre +{fraction:g}")
    return torch.stack(candidates, dim=1), labels


@dataclass(frozen=True)
class GlobalSearchResult(SearchResult):
    """:class:`SearchResult` of the global search, with where the winner came from."""

    start: str
    """Label of the start whose descendants won (``stay``, ``laa``, a cluster, ``random 2``,
    or ``DE population`` when differential evolution found it)."""
    stage: str
    """The stage that found the winner: ``start``, ``CMA-ES run r``, ``DE`` or ``polish``."""


class _Provenance:
    """Per task the start and stage of the incumbent, updated with it."""

    def __init__(self, incumbent: _Incumbent) -> None:
        self.incumbent = incumbent
        self.start = [""] * incumbent.reward.size
        self.stage = [""] * incumbent.reward.size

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


def _cma_runs(
    objective: BatchObjective,
    provenance: _Provenance,
    starts: Array,
    labels: Sequence[Sequence[str]],
    steps: Array,
    population: int,
    budget: int,
    rngs: Sequence[np.random.Generator],
    stage: str,
) -> None:
    """CMA-ES runs from ``starts [T, R, D]`` one after the other (IPOP: run r has population
    ``population 2^r``), each with ``budget // R`` evaluations per task; the T tasks' runs go
    in lockstep, their populations scored in one env batch per generation."""
    num_tasks, runs = starts.shape[:2]
    for run in range(runs):
        size = population * 2**run
        strategies = [
            cma.CMAEvolutionStrategy(
                starts[task, run], 1.0, _cma_options(size, rngs[task], CMA_stds=steps)
            )
            for task in range(num_tasks)
        ]
        name = f"{stage} {run}" if runs > 1 else stage
        starts_of_run = [labels[t][run] for t in range(num_tasks)]

        def record(candidates: Array, index: Index, evaluation: Evaluation) -> None:
            provenance.update(candidates, index, evaluation, starts_of_run, name)  # noqa: B023

        for _ in range(max((budget // runs) // size, 1)):
            if not _cma_generation(strategies, objective, size, record):
                break


def global_search(
    objective: BatchObjective,
    config: GlobalSearchConfig | None = None,
    progress: bool = False,
    initial: Mapping[str, Array] | None = None,
) -> list[GlobalSearchResult]:
    """The global per-task reference: the best feasible candidate of a multi-start search.

    1. Starts, scored in one batch: the start formation (stay), the geometric formations
       (LAA, RAA), the compact clusters of :func:`cluster_actions` and ``random_starts``
       uniformly random action vectors.
    2. Restarting CMA-ES (:func:`_cma_runs`) from the ``restarts`` best distinct starts of
       each task, steps ``step_m`` / ``weight_step``, doubling populations.
    3. Differential evolution (scipy, as :func:`de_search`) whose initial population holds
       the starts ranked best and the best start spread by up to ``de_init_sigma``.
    4. A polish: one CMA-ES run from the incumbent with steps ``polish_step_m``.

    Every candidate is checked for C5 (C1-C4 hold by construction); the incumbent is the best
    feasible one. Per task the result records which start its lineage began at and which stage
    found it.

    Args:
        objective: the T tasks.
        config: starts, budget and settings.
        progress: show a progress bar.
        initial: more starts, label -> ``[T, 4N]`` actions in [0, 1] (other methods' decisions,
            so that the reference is at least as good as each; the error-free reference when
            re-optimising under position errors).
    """
    config = config or GlobalSearchConfig()
    tic = time.perf_counter()
    start_count = objective.evaluations.copy()
    num_tasks, dimension = objective.num_tasks, objective.dimension
    incumbent = _Incumbent(num_tasks, dimension)
    provenance = _Provenance(incumbent)
    rngs = [_task_rng(config, task) for task in range(num_tasks)]
    clusters, cluster_labels = cluster_actions(objective.tasks, objective.scenario, config)
    random = np.stack([rng.random((config.random_starts, dimension)) for rng in rngs])
    initial = initial or {}
    given = np.zeros((num_tasks, len(initial), dimension))
    for column, actions in enumerate(initial.values()):
        given[:, column] = actions
    starts = np.concatenate(
        (
            _seed_candidates(objective, config),
            clusters.flatten(start_dim=-2).numpy(),
            random,
            given,
        ),
        axis=1,
    )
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
    index = np.repeat(np.arange(num_tasks), num_starts)
    evaluation = objective(starts.reshape(num_tasks * num_starts, -1), index)
    for task in range(num_tasks):  # each start, to record its label
        mine = np.flatnonzero(index == task)
        for row in mine:
            provenance.update(
                starts.reshape(-1, dimension)[row : row + 1],
                index[row : row + 1],
                Evaluation(*(a[row : row + 1] for a in evaluation)),
                [labels[row - mine[0]]] * num_tasks,
                "start",
            )
    score = np.where(evaluation.violated_pairs == 0, evaluation.reward, -np.inf).reshape(
        num_tasks, num_starts
    )
    ranked = np.argsort(-score, axis=-1, kind="stable")
    remaining = config.budget - num_starts
    steps = _coordinate_steps(objective, config.step_m, config.weight_step)
    chosen = ranked[:, : config.restarts]
    _cma_runs(
        objective,
        provenance,
        np.take_along_axis(starts, chosen[..., None], axis=1),
        [[labels[s] for s in row] for row in chosen],
        steps,
        config.population,
        int(remaining * config.cmaes_share),
        rngs,
        "CMA-ES run",
    )
    de_generations = int(remaining * config.de_share) // config.de_population
    for task in tqdm(range(num_tasks), desc="DE", disable=not progress or de_generations < 1):
        if de_generations < 1:
            break
        best = np.take_along_axis(starts[task], ranked[task, :, None], axis=0)
        init = _spread_population(
            best[: config.de_population // 4],
            config.de_population,
            config.de_init_sigma,
            rngs[task],
        )

        def loss(x: Array, task: int = task) -> Array:
            candidates = np.clip(x.T, 0.0, 1.0)
            index = np.full(candidates.shape[0], task)
            evaluation = objective(candidates, index)
            provenance.update(candidates, index, evaluation, ["DE population"] * num_tasks, "DE")
            return -evaluation.reward

        differential_evolution(
            loss,
            [(0.0, 1.0)] * dimension,
            maxiter=de_generations - 1,
            popsize=1,
            init=init,
            tol=0.0,
            recombination=0.9,
            seed=rngs[task],
            polish=False,
            updating="deferred",
            vectorized=True,
        )
    polish_budget = int(config.budget - (objective.evaluations - start_count).max())
    if polish_budget >= config.population:
        _cma_runs(
            objective,
            provenance,
            incumbent.actions[:, None].copy(),
            [[start] for start in provenance.start],
            steps * config.polish_step_m / config.step_m,
            config.population,
            polish_budget,
            rngs,
            "polish",
        )
    wall = np.full(num_tasks, (time.perf_counter() - tic) / num_tasks)
    return [
        GlobalSearchResult(
            **{f.name: getattr(result, f.name) for f in dataclasses.fields(result)},
            start=provenance.start[task],
            stage=provenance.stage[task],
        )
        for task, result in enumerate(
            incumbent.results("global", objective.evaluations - start_count, wall)
        )
    ]
