"""The task sets the studies score on: seeded, drawn once, the same for every method.

* :func:`study_task_set` — T tasks of the training distribution of a scenario, float64,
  from one seed: the optimality-gap study's tasks, shared by every study that compares with
  an optimiser's reference (position error, reward scale, versus stay);
* :func:`run_task_set` — a run's fixed evaluation set (``eval_tasks`` from ``eval_seed``, as
  the training loop draws it for ``eval/*``).
"""

from __future__ import annotations

import torch

from uavcb.env.core import Task, UVAAEnv
from uavcb.runs.config import TrainConfig, make_env
from uavcb.scenario import Scenario

__all__ = ["study_task_set", "run_task_set"]


def study_task_set(scenario: Scenario, tasks: int, seed: int) -> Task:
    """``tasks`` tasks of ``scenario`` (start positions ``[T, N, 3]``, start weights ``[T, N]``,
    BS ``[T, 3]``; float64, CPU) from ``seed``."""
    env = UVAAEnv(scenario, num_envs=tasks, seed=seed, dtype=torch.float64)
    return env.sample_tasks()


def run_task_set(config: TrainConfig) -> Task:
    """The run's fixed evaluation task set (``eval_tasks`` tasks from ``eval_seed``, in the
    run's env and dtype, as the training loop draws it)."""
    return make_env(config, config.eval_tasks, seed=config.eval_seed).sample_tasks()
