"""The robust per-task reference: the global search re-run for the expected reward under a
hover position error, at several error points of one scenario.

A *point* is a hover error ``(sigma [m], loop)`` (:mod:`uavcb.physics.position`); its
objective is :class:`~uavcb.optimise.objective.BatchObjective` with that error (the expected
reward in closed form). :func:`robust_references` solves every point of a list in order with
:func:`~uavcb.optimise.global_search.global_search`, started also from the error-free
reference, from that reference spread about its centroid (:func:`spread_actions`: an error
washes out the cross terms of a compact formation, so the robust one tends to be the same shape,
wider) and from the optima of the point's neighbours solved before it; then it exchanges
optima between neighbours until none improves (each point keeps, per task, the best of its own
optimum and its neighbours' scored at its own error), so that a point's reference is never
worse than a neighbour's decision there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from uavcb.env.core import ACTION_DIM, Task
from uavcb.optimise.common import SearchResult
from uavcb.optimise.global_search import GlobalSearchConfig, global_search
from uavcb.optimise.objective import Array, BatchObjective
from uavcb.scenario import Scenario

__all__ = [
    "ERROR_FREE",
    "ErrorPoint",
    "ROBUST",
    "decision_array",
    "error_objective",
    "robust_references",
    "spread_actions",
]

ERROR_FREE = "global (error-free)"
"""The global reference optimised without error (then exposed to it), and its label among the
robust search's starts."""
ROBUST = "global (robust)"
"""The global reference re-optimised for the expected reward at each error point."""

ErrorPoint = tuple[float, str]
"""A hover error: per-axis standard deviation sigma [m] and the synchronisation loop."""


def decision_array(results: Sequence[SearchResult]) -> Array:
    """``[T, 4N]`` flat actions of a search's per-task results."""
    return np.stack([result.actions.reshape(-1) for result in results])


def error_objective(tasks: Task, scenario: Scenario, point: ErrorPoint) -> BatchObjective:
    """The expected-reward objective of ``tasks`` under the hover error ``point``."""
    sigma, sync = point
    return BatchObjective(tasks, scenario.with_(position_error_std_m=sigma, position_sync=sync))


def spread_actions(actions: Array, factors: Sequence[float]) -> Array:
    """``[T, F, 4N]``: each formation of ``actions [T, 4N]`` scaled about its centroid by each
    factor (``c + f (p - c)`` in action units, which the env maps affinely onto the box, so the
    same in metres), clipped to the box; the weights are kept.

    Factors >= 1 keep C5 (d_min) wherever the clip does not bind.
    """
    formations = actions.reshape(actions.shape[0], -1, ACTION_DIM)  # [T, N, 4]
    centre = formations[..., :3].mean(axis=-2, keepdims=True)
    spread = np.repeat(formations[:, None], len(factors), axis=1)  # [T, F, N, 4]
    scale = np.asarray(factors, dtype=np.float64)[None, :, None, None]
    spread[..., :3] = np.clip(
        centre[:, None] + scale * (formations[:, None, :, :3] - centre[:, None]), 0, 1
    )
    return spread.reshape(actions.shape[0], len(factors), actions.shape[-1])


def _feasible_reward(objective: BatchObjective, actions: Array) -> Array:
    """``[T]`` reward of one decision per task, ``-inf`` where it breaks C5."""
    evaluation = objective(actions, np.arange(objective.num_tasks))
    return np.where(evaluation.violated_pairs == 0, evaluation.reward, -np.inf)


def robust_references(
    tasks: Task,
    scenario: Scenario,
    points: Sequence[ErrorPoint],
    error_free: Array,
    config: GlobalSearchConfig,
    *,
    neighbours: Sequence[Sequence[int]] | None = None,
    spreads: Sequence[float] = (),
    progress: bool = False,
) -> list[Array]:
    """The robust global reference at every hover-error point of ``scenario``'s ``tasks``.

    Points with sigma = 0 start from ``error_free``; point p with sigma > 0 (in order) runs
    :func:`~uavcb.optimise.global_search.global_search` for its expected reward, whose starts
    include ``error_free``, ``error_free`` spread by each factor of ``spreads``
    (:func:`spread_actions`) and the optima of ``neighbours[p]`` solved before p. Then, pass
    after pass until nothing changes, each point takes per task the best C5-feasible decision
    among its optimum and its neighbours' optima scored at its own error (a point at sigma = 0
    too, where a neighbour's optimum can beat a short error-free search).

    Args:
        tasks: T tasks (``[T, N, 3]`` starts, ``[T, 3]`` BSs) [m].
        scenario: the scenario of the tasks (its own hover error is replaced by each point's).
        points: P hover errors ``(sigma [m], loop)``.
        error_free: ``[T, 4N]`` the error-free reference's actions in [0, 1].
        config: the search at each point with sigma > 0.
        neighbours: per point the indices of its neighbours (none: every point on its own).
        spreads: scale factors of the error-free reference among the starts.
        progress: show the searches' progress bars.

    Returns:
        P arrays ``[T, 4N]`` of actions in [0, 1], the robust reference at each point.
    """
    neighbours = neighbours or [()] * len(points)
    if len(neighbours) != len(points):
        raise ValueError(
            f"neighbours must have one entry per point ({len(points)}), got {len(neighbours)}"
        )
    objectives = [error_objective(tasks, scenario, point) for point in points]
    spread = spread_actions(error_free, spreads)
    optima: list[Array | None] = [None] * len(points)
    for p, (sigma, _) in enumerate(points):
        if sigma == 0:
            optima[p] = error_free
            continue
        initial = {ERROR_FREE: error_free}
        initial |= {f"spread x{f:g}": spread[:, i] for i, f in enumerate(spreads)}
        initial |= {
            f"point {q}": optimum for q in neighbours[p] if (optimum := optima[q]) is not None
        }
        optima[p] = decision_array(global_search(objectives[p], config, progress, initial=initial))
    solved: list[Array] = [optimum for optimum in optima if optimum is not None]
    for _ in range(len(points)):
        changed = False
        for p, objective in enumerate(objectives):
            best, score = solved[p], _feasible_reward(objective, solved[p])
            for q in neighbours[p]:
                other = _feasible_reward(objective, solved[q])
                better = other > score
                if better.any():
                    best = np.where(better[:, None], solved[q], best)
                    score = np.maximum(score, other)
                    changed = True
            solved[p] = best
        if not changed:
            break
    return solved
