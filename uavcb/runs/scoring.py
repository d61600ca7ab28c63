"""The scoring protocol: how every number of a decision rule on a task set is computed.

One slot of every task of a *named task set* (:data:`TASK_SETS`) is flown with the rule's
deterministic actions; :func:`score_tasks` reports, as means over the tasks, the reward per
agent (paper Eq. 14), its difference to stay's on the same tasks in the same env (every UAV
keeps its start, all I = 1), the rate, the flight energy, the gain, the d_min violations decided
(before the C5 safety layer) and flown (after it), and what the safety layer added. Which env
it is flown in is the *protocol* (:data:`PROTOCOLS`):

* ``deployed`` — the C5 safety layer on and the hover error in its closed-form expectation
  (:func:`~uavcb.runs.policy.deployed_env`): every evaluation, ``uavcb evaluate``, the studies
  and ``summary.json``'s ``deployed_eval``;
* ``raw`` — the env the run trained in (no safety layer unless it trained with one, the hover
  error drawn): the training curve ``eval/*`` and ``summary.json``'s ``initial_eval`` and
  ``final_eval``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
from torch import Tensor

from uavcb.env.core import Observation, Task, UVAAEnv

__all__ = ["Act", "PROTOCOLS", "TASK_SETS", "outcome_metrics", "safety_metrics", "score_tasks"]

Act = Callable[[Observation], Tensor]
"""A decision rule: observations ``([B, N, O], [B, N, S])`` -> actions ``[B, N, 4]`` in [0, 1]."""

PROTOCOLS: dict[str, str] = {
    "deployed": "deterministic actions, C5 safety layer on, hover error in closed-form expectation",
    "raw": "deterministic actions in the env as trained (no safety layer unless trained with "
    "it, hover error drawn)",
}
"""The protocols a number comes from (module docstring)."""

TASK_SETS: dict[str, str] = {
    "run-eval": "a run's fixed evaluation tasks: eval_tasks (256) from eval_seed (12345) of its "
    "scenario, as eval/* (experiments.tasks.run_task_set)",
    "study": "tasks of a scenario's training distribution, float64, from a study's task_seed "
    "(optimality-gap: 12 from 31415; experiments.tasks.study_task_set), shared by the studies "
    "that compare with a reference",
}
"""The named task sets every number is scored on (``uavcb list``)."""


def outcome_metrics(prefix: str, reward: Tensor, info: Mapping[str, Tensor]) -> dict[str, float]:
    """Mean physical outcome of a batch of slots under ``prefix/``."""
    values = {
        "reward": reward.mean(),
        "rate_bps": info["rate_bps"].mean(),
        "energy_j": info["total_energy_j"].mean(),
        "gain": info["gain"].mean(),
        "violations": info["violated_pairs"].mean(),
        "clipped_fraction": info["clipped_fraction"].mean(),
    }
    return {f"{prefix}/{name}": float(value) for name, value in values.items()}


def safety_metrics(prefix: str, info: Mapping[str, Tensor]) -> dict[str, float]:
    """The safety layer over a batch of tasks under ``prefix/``: the mean violating pairs of the
    decisions and energy added [J], the largest displacement of a UAV [m]."""
    return {
        f"{prefix}/violations_decided": float(info["violated_pairs_decided"].mean()),
        f"{prefix}/safety_energy_j": float(info["safety_energy_j"].mean()),
        f"{prefix}/safety_displacement_m": float(info["safety_displacement_m"].max()),
    }


@torch.no_grad()
def score_tasks(act: Act, env: UVAAEnv, tasks: Task, prefix: str = "eval") -> dict[str, float]:
    """``act``'s deterministic decisions on the T ``tasks`` flown in ``env`` (its protocol), and
    stay's on the same tasks.

    Args:
        act: the decision rule (a trained or fixed policy, or any callable).
        env: an env of T tasks; its config is the protocol (:data:`PROTOCOLS`).
        tasks: the T tasks (start ``[T, N, 3]`` [m], weights ``[T, N]``, BS ``[T, 3]`` [m]).
        prefix: the metrics' namespace.

    Returns:
        :func:`outcome_metrics`, :func:`safety_metrics` and ``<prefix>/vs_stay`` (reward per
        agent minus stay's).
    """
    result = env.step(act(env.reset(task=tasks)))
    metrics = {
        **outcome_metrics(prefix, result.reward, result.info),
        **safety_metrics(prefix, result.info),
    }
    env.reset(task=tasks)
    ones = torch.ones_like(env.task.start_weights)
    stay = env.step(env.targets_to_actions(env.task.start_positions, ones))
    metrics[f"{prefix}/vs_stay"] = metrics[f"{prefix}/reward"] - float(stay.reward.mean())
    return metrics
