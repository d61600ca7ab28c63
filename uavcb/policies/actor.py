"""Stacked per-agent actor: an MLP body and a distribution head over ``[0, 1]^act_dim``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor

from uavcb.policies.heads import make_head
from uavcb.policies.stacked import StackedMLP, StackedModule

__all__ = ["StackedActor"]


class StackedActor(StackedModule):
    """Per-agent stochastic policies ``pi_i(a_i | o_i)`` with stacked weights.

    Agent ``i``'s parameters are row ``i`` of ``body`` and ``head`` parameters (see
    :class:`~uavcb.policies.stacked.StackedModule` for the flat per-agent layout used by the
    trust-region step). Distribution parameters are ``[batch, n_agents, act_dim, 2]``; store them
    detached as the old policy and pass them back to :meth:`kl`. For one agent's update,
    ``head.log_prob(forward_agent(i, obs[:, i:i+1]), actions[:, i:i+1])`` and
    ``head.kl(old[:, i:i+1], forward_agent(i, obs[:, i:i+1]))`` evaluate agent ``i`` alone.

    Args:
        n_agents: number of agents (``1``: one policy shared by all agents).
        obs_dim: observation size per agent.
        act_dim: action dimensions per agent, each in ``[0, 1]``.
        head: distribution head name in :data:`~uavcb.policies.heads.HEADS`.
        hidden_sizes: widths of the ReLU hidden layers.
        output_gain: orthogonal-init gain of the output layer (0.01: near-input-independent start).
        head_options: keyword options of the head (e.g. ``{"init_std": 0.25}`` for ``"gaussian"``).
        generator: RNG of the weight initialisation (the global RNG when ``None``).
    """

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        head: str = "beta",
        hidden_sizes: Sequence[int] = (64, 64),
        output_gain: float = 0.01,
        *,
        head_options: Mapping[str, float] | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__(n_agents)
        self.head = make_head(head, n_agents, act_dim, **(head_options or {}))
        self.body = StackedMLP(
            n_agents,
            obs_dim,
            hidden_sizes,
            self.head.n_inputs,
            output_gain=output_gain,
            generator=generator,
        )

    def forward(self, obs: Tensor) -> Tensor:
        """Distribution parameters ``[batch, n_agents, act_dim, 2]`` of observations
        ``obs`` ``[batch, n_agents, obs_dim]``."""
        return self.head(self.body(obs))

    @torch.no_grad()
    def sample(
        self, obs: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """Draw actions for rollouts (no autograd graph).

        Args:
            obs: ``[batch, n_agents, obs_dim]`` observations.
            generator: RNG of the draws (the global RNG when ``None``).

        Returns:
            ``actions`` ``[batch, n_agents, act_dim]`` and their ``log_prob`` ``[batch, n_agents]``
            [nats].
        """
        params = self(obs)
        actions = self.head.sample(params, generator)
        return actions, self.head.log_prob(params, actions)

    def log_prob(self, obs: Tensor, actions: Tensor) -> Tensor:
        """``log pi_i(a_i | o_i)`` ``[batch, n_agents]`` [nats] of ``actions``
        ``[batch, n_agents, act_dim]``."""
        return self.head.log_prob(self(obs), actions)

    def entropy(self, obs: Tensor) -> Tensor:
        """Policy entropy ``[batch, n_agents]`` [nats] at ``obs`` ``[batch, n_agents, obs_dim]``."""
        return self.head.entropy(self(obs))

    def deterministic(self, obs: Tensor) -> Tensor:
        """Mean action ``[batch, n_agents, act_dim]`` (evaluation policy)."""
        return self.head.mean(self(obs))

    def kl(self, obs: Tensor, old_params: Tensor) -> Tensor:
        """``KL(pi_old(. | o) || pi(. | o))`` ``[batch, n_agents]`` [nats].

        Args:
            obs: ``[batch, n_agents, obs_dim]`` observations.
            old_params: ``[batch, n_agents, act_dim, 2]`` detached parameters of the old policy.
        """
        return self.head.kl(old_params, self(obs))
