"""Stacked per-agent state-value critic."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from uavcb.policies.stacked import StackedMLP, StackedModule

__all__ = ["StackedCritic"]


class StackedCritic(StackedModule):
    """Per-agent value functions ``V_i(s_i)`` with stacked weights (output gain 1).

    Args:
        n_agents: number of agents (``1``: one critic shared by all agents).
        state_dim: (agent-specific) global state size per agent.
        hidden_sizes: widths of the ReLU hidden layers.
        generator: RNG of the weight initialisation (the global RNG when ``None``).
    """

    def __init__(
        self,
        n_agents: int,
        state_dim: int,
        hidden_sizes: Sequence[int] = (64, 64),
        *,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__(n_agents)
        self.body = StackedMLP(n_agents, state_dim, hidden_sizes, 1, generator=generator)

    def forward(self, state: Tensor) -> Tensor:
        """Values ``[batch, n_agents]`` of states ``state`` ``[batch, n_agents, state_dim]``."""
        return self.body(state).squeeze(-1)
