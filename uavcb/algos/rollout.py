"""One batch of one-slot episodes under a learner's behaviour policy."""

from __future__ import annotations

import torch

from uavcb.algos.base import Learner, Rollout
from uavcb.env.core import StepResult, UVAAEnv

__all__ = ["collect_rollout"]


@torch.no_grad()
def collect_rollout(env: UVAAEnv, learner: Learner) -> tuple[Rollout, StepResult]:
    """Reset ``env`` to B new tasks, act with ``learner``'s stochastic policy and step.

    Returns:
        The :class:`Rollout` (``[B, N, ...]`` tensors on the env's device) and the env's
        :class:`StepResult` (rewards ``[B, N]`` and the physical outcome ``info`` per task).
    """
    observation = env.reset()
    policy = learner.act(observation.obs, observation.state)
    result = env.step(policy.actions)
    rollout = Rollout(
        observation.obs,
        observation.state,
        policy.actions,
        policy.log_prob,
        result.reward,
        result.obs,
        result.state,
    )
    return rollout, result
