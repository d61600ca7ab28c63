"""Per-task optimisation references (beyond the paper): solve each task directly.

The paper argues that optimising every task (UCBMOP, paper Eq. optimization_problem_1..6) is too
slow for the swarm's decision loop and that MADRL learns a good trade-off instead, but it never
measures how far the learned policies are from what per-task optimisation reaches. These
optimisers give that reference. A *reference* here is an optimiser's best decision for one task;
a *baseline* (:mod:`uavcb.baselines`: stay, LAA, RAA) is a fixed policy.

* :mod:`~uavcb.optimise.objective`: what a candidate scores (:class:`BatchObjective`, one env
  batch per call, float64; the expected reward under the scenario's hover error).
* :mod:`~uavcb.optimise.starts`: candidate starts (stay, the geometric formations, compact
  clusters and directivity shapes) and populations spread around them.
* Single objective, the scalarised reward the learners see: :func:`cmaes_search` (CMA-ES,
  :mod:`~uavcb.optimise.cmaes`), :func:`de_search` (scipy's differential evolution,
  :mod:`~uavcb.optimise.de`), and :func:`global_search` (the global multi-start reference,
  :mod:`~uavcb.optimise.global_search`), each returning the best *feasible* candidate ever
  scored per task (:class:`SearchResult`).
* Bi-objective (rate, total flight energy): :func:`nsga2_front` (NSGA-II, pymoo,
  :mod:`~uavcb.optimise.nsga2`), the Pareto front of every feasible candidate scored
  (:class:`ParetoFront`).
* :mod:`~uavcb.optimise.common`: the base config, budgets, the feasible incumbent, per-task
  random streams (task t of seed s draws from ``(s, t)``).
"""

from uavcb.optimise.cmaes import CMAESConfig, cmaes_search
from uavcb.optimise.common import SearchConfig, SearchResult
from uavcb.optimise.de import DEConfig, de_search
from uavcb.optimise.global_search import (
    TINY_GLOBAL_SEARCH,
    GlobalSearchConfig,
    GlobalSearchResult,
    global_search,
)
from uavcb.optimise.nsga2 import NSGA2Config, ParetoFront, nsga2_front
from uavcb.optimise.objective import BatchObjective, Evaluation
from uavcb.optimise.starts import (
    CLUSTER_SHAPES,
    cluster_actions,
    directivity_shape,
    seed_candidates,
    start_actions,
)

__all__ = [
    "CLUSTER_SHAPES",
    "BatchObjective",
    "CMAESConfig",
    "DEConfig",
    "Evaluation",
    "TINY_GLOBAL_SEARCH",
    "GlobalSearchConfig",
    "GlobalSearchResult",
    "NSGA2Config",
    "ParetoFront",
    "SearchConfig",
    "SearchResult",
    "cluster_actions",
    "cmaes_search",
    "de_search",
    "directivity_shape",
    "global_search",
    "nsga2_front",
    "seed_candidates",
    "start_actions",
]
