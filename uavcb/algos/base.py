"""What every learner exchanges with the training loop, and the sizes of its networks.

Episodes are one slot long, so a rollout is one batch of B independent tasks: observations,
global states, the actions taken, their log-probabilities and the per-agent rewards.
:func:`network_sizes` counts a learner's input widths, MACs and parameters exactly (the terms of
the paper's complexity analysis, Sec. 4.2.4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol

import torch
from torch import Tensor, nn

from uavcb.env.actions import ActionMap
from uavcb.env.core import UVAAEnv
from uavcb.policies.stacked import StackedLinear
from uavcb.scenario import Scenario

__all__ = [
    "EnvSpec",
    "PolicyOutput",
    "Rollout",
    "Learner",
    "CheckpointMixin",
    "collect_rollout",
    "network_sizes",
]


@dataclass(frozen=True)
class EnvSpec:
    """Sizes of the game a learner is built for."""

    num_agents: int
    """N agents (UAVs)."""
    obs_dim: int
    """O, length of one agent's observation."""
    state_dim: int
    """S, length of one agent's global state."""
    action_dim: int
    """A = 4: (x, y, z, I) in [0, 1] (:mod:`uavcb.env.actions`)."""
    scenario: Scenario | None = None
    """The physical scenario (for policies that plan in physical units, e.g. formations)."""
    action_map: ActionMap | None = None
    """How the env turns actions into targets (policies that plan targets invert it); ``None``
    = the paper's absolute map on ``scenario``."""


class PolicyOutput(NamedTuple):
    """Actions chosen for B tasks."""

    actions: Tensor
    """``[B, N, A]`` actions (Gaussian samples may leave [0, 1]; the env clips)."""
    log_prob: Tensor
    """``[B, N]`` log-probability of each agent's action (zeros for deterministic policies)."""


class Rollout(NamedTuple):
    """One batch of one-slot episodes."""

    obs: Tensor
    """``[B, N, O]`` local observations."""
    state: Tensor
    """``[B, N, S]`` global states."""
    actions: Tensor
    """``[B, N, A]`` actions as sampled (before the env's clipping)."""
    log_prob: Tensor
    """``[B, N]`` log-probabilities under the behaviour policy."""
    reward: Tensor
    """``[B, N]`` per-agent rewards; with one-slot episodes the return equals the reward."""
    next_obs: Tensor
    """``[B, N, O]`` observations after the slot (terminal)."""
    next_state: Tensor
    """``[B, N, S]`` global states after the slot (terminal)."""


class Learner(Protocol):
    """The interface the training loop drives."""

    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Actions for observations ``[B, N, O]`` (and global states ``[B, N, S]``)."""
        ...

    def update(self, rollout: Rollout) -> dict[str, float]:
        """One learning step on ``rollout``; returns named losses and statistics."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (networks, optimisers, RNG)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        ...


class CheckpointMixin:
    """``state_dict`` / ``load_state_dict`` for learners: the state of every attribute named in
    ``checkpointed`` (modules, optimisers, buffers, normalisers) and of ``self.generator``."""

    checkpointed: ClassVar[tuple[str, ...]]
    """Names of the attributes that have a ``state_dict``."""
    generator: torch.Generator

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly."""
        state = {name: getattr(self, name).state_dict() for name in self.checkpointed}
        state["generator"] = self.generator.get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        for name in self.checkpointed:
            getattr(self, name).load_state_dict(state[name])
        self.generator.set_state(state["generator"])


@torch.no_grad()
def collect_rollout(env: UVAAEnv, learner: Learner) -> tuple[Rollout, dict[str, Tensor]]:
    """One batch of ``env.num_envs`` one-slot episodes: new tasks, the learner's actions, the slot.

    Returns:
        The rollout and the slot's physical outcome (:meth:`UVAAEnv.step`'s ``info``).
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
    return rollout, result.info


def _layers(learner: Learner, name: str) -> list[StackedLinear]:
    module = getattr(learner, name, None)
    if not isinstance(module, nn.Module):
        raise ValueError(f"{type(learner).__name__} has no {name} network")
    return [layer for layer in module.modules() if isinstance(layer, StackedLinear)]


def network_sizes(learner: Learner) -> dict[str, int]:
    """Exact sizes of a learner's ``actor`` and ``critic`` (stacked or shared MLPs).

    Returns:
        ``actor_input`` / ``critic_input`` (input widths z_0), ``actor_macs`` / ``critic_macs``
        (``W = sum_i z_{i-1} z_i`` of one agent's network: MACs per sample, biases aside) and
        ``parameters`` (actor + critic, every agent's rows).
    """
    sizes: dict[str, int] = {}
    for name in ("actor", "critic"):
        layers = _layers(learner, name)
        sizes[f"{name}_input"] = int(layers[0].weight.shape[1])
        sizes[f"{name}_macs"] = sum(int(layer.weight[0].numel()) for layer in layers)
    sizes["parameters"] = sum(
        int(p.numel()) for name in ("actor", "critic") for p in getattr(learner, name).parameters()
    )
    return sizes
