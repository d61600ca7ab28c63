"""Per-agent networks with stacked weights: one batched matmul evaluates every agent.

Agent ``i``'s weights are row ``i`` of every parameter (leading dimension ``n_agents``), so a
forward pass over ``[batch, n_agents, features]`` is one ``torch.baddbmm`` per layer instead of a
Python loop over agents. With ``n_agents == 1`` the single network is shared by every agent
(MAPPO-style parameter sharing): the agents are folded into the batch.

R runs trained at once stack their networks too: rows ``r G .. r G + G - 1`` are run ``r``'s
``G`` networks (``G = n_agents``, or 1 for a shared network), and a row may serve several
consecutive agent columns of the input (a shared network serves all ``N`` agents of its run).

The trust-region update of agent ``i`` (HATRPO, paper Eq. 20,
``eq:closed_form_policy_update_of_HATRPO``) works on agent ``i``'s parameters as one flat vector:
:func:`agent_rows` slices row ``i`` of every stacked tensor (or of its gradient) out into it, and
:meth:`StackedModule.flat_agent_params` / :meth:`StackedModule.set_flat_agent_params` read and
write the parameters of several rows (one agent of each run) in that layout, ``[R, n]``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import cast

import torch
from torch import Tensor, nn

__all__ = ["agent_rows", "StackedModule", "StackedLinear", "StackedMLP"]


def agent_rows(tensors: Iterable[Tensor], agent: int) -> Tensor:
    """Row ``agent`` of each stacked tensor, flattened and concatenated.

    Args:
        tensors: tensors shaped ``[n_agents, ...]`` (parameters or their gradients), in the order
            of ``module.parameters()``.
        agent: agent index in ``[0, n_agents)``.

    Returns:
        ``[n_agent_params]`` flat vector (a differentiable function of ``tensors``).
    """
    return torch.cat([tensor[agent].reshape(-1) for tensor in tensors])


class StackedModule(nn.Module):
    """Base of modules whose every parameter is stacked over agents (leading dim ``n_agents``)."""

    def __init__(self, n_agents: int) -> None:
        super().__init__()
        if n_agents < 1:
            raise ValueError(f"n_agents={n_agents}: must be >= 1")
        self.n_agents = n_agents

    @property
    def n_agent_params(self) -> int:
        """Number of parameters of one agent."""
        return sum(math.prod(parameter.shape[1:]) for parameter in self.parameters())

    def flat_agent_params(self, rows: Sequence[int]) -> Tensor:
        """The parameters of rows ``rows`` as a detached copy, ``[len(rows), n_agent_params]``
        (row ``k`` of the result in the layout of :func:`agent_rows`)."""
        index = torch.as_tensor(rows, dtype=torch.long)
        return torch.cat(
            [parameter.detach()[index].reshape(len(index), -1) for parameter in self.parameters()],
            dim=1,
        )

    def set_flat_agent_params(self, rows: Sequence[int], flat: Tensor) -> None:
        """Overwrite the parameters of rows ``rows`` in place; the other rows are untouched.

        Args:
            rows: distinct row indices in ``[0, n_agents)``.
            flat: ``[len(rows), n_agent_params]`` values in the layout of
                :meth:`flat_agent_params`.
        """
        if flat.shape != (len(rows), self.n_agent_params):
            raise ValueError(
                f"flat.shape={tuple(flat.shape)}: expected ({len(rows)}, {self.n_agent_params})"
            )
        index = torch.as_tensor(rows, dtype=torch.long)
        offset = 0
        with torch.no_grad():
            for parameter in self.parameters():
                size = math.prod(parameter.shape[1:])
                values = flat[:, offset : offset + size].reshape(len(index), *parameter.shape[1:])
                parameter.index_copy_(0, index.to(parameter.device), values)
                offset += size


class StackedLinear(StackedModule):
    """``n_agents`` independent affine maps, evaluated in the agent-major layout.

    Parameters: ``weight`` ``[n_agents, in_features, out_features]`` (the transpose of
    ``nn.Linear.weight`` per agent) and ``bias`` ``[n_agents, out_features]``. Weights are
    orthogonal per agent with gain ``gain``; biases are zero.
    """

    def __init__(
        self,
        n_agents: int,
        in_features: int,
        out_features: int,
        *,
        gain: float,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__(n_agents)
        self.weight = nn.Parameter(torch.empty(n_agents, in_features, out_features))
        self.bias = nn.Parameter(torch.zeros(n_agents, out_features))
        with torch.no_grad():
            for agent_weight in self.weight:
                nn.init.orthogonal_(agent_weight, gain=gain, generator=generator)

    def forward(self, x: Tensor) -> Tensor:
        """Apply each agent's map to its own rows.

        Args:
            x: ``[n_agents, rows, in_features]`` (agent-major).

        Returns:
            ``[n_agents, rows, out_features]``.
        """
        return torch.baddbmm(self.bias.unsqueeze(1), x, self.weight)


class StackedMLP(StackedModule):
    """Per-agent MLPs ``in -> hidden... -> out`` with stacked weights.

    Equivalent, agent by agent, to ``nn.Sequential(nn.Linear, activation, ..., nn.Linear)`` whose
    ``Linear`` weights are the transposes of ``layers[k].weight[i]``. Hidden layers are orthogonal
    with gain ``hidden_gain`` (sqrt(2) for ReLU), the output layer with gain ``output_gain``
    (0.01 for actors, so the initial policy barely depends on the input); biases zero.

    Args:
        n_agents: number of stacked networks; ``1`` shares one network across all agents.
        in_features: input size per agent.
        hidden_sizes: widths of the hidden layers.
        out_features: output size per agent.
        activation: activation module class placed after each hidden layer.
        output_gain: orthogonal-init gain of the output layer.
        hidden_gain: orthogonal-init gain of the hidden layers.
        generator: RNG of the initialisation (the global RNG when ``None``).
    """

    def __init__(
        self,
        n_agents: int,
        in_features: int,
        hidden_sizes: Sequence[int] = (64, 64),
        out_features: int = 1,
        *,
        activation: type[nn.Module] = nn.ReLU,
        output_gain: float = 1.0,
        hidden_gain: float = math.sqrt(2.0),
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__(n_agents)
        self.in_features = in_features
        self.out_features = out_features
        sizes = (in_features, *hidden_sizes, out_features)
        gains = [hidden_gain] * len(hidden_sizes) + [output_gain]
        self.layers = nn.ModuleList(
            StackedLinear(n_agents, n_in, n_out, gain=gain, generator=generator)
            for n_in, n_out, gain in zip(sizes[:-1], sizes[1:], gains, strict=True)
        )
        self.activation = activation()

    def forward(self, x: Tensor) -> Tensor:
        """Evaluate every agent's network on its own inputs in one batched call per layer.

        Args:
            x: ``[batch, agents, in_features]`` with ``agents`` a multiple of the rows of
                weights: row ``k`` serves the ``agents / rows`` consecutive columns from
                ``k agents / rows`` (one row, a shared network, serves every agent).

        Returns:
            ``[batch, agents, out_features]``.
        """
        return self.after_first(self.first_affine(x), *x.shape[:2])

    def first_affine(self, x: Tensor) -> Tensor:
        """The first layer's affine map of :meth:`forward` (before its activation), agent-major:
        ``[batch, agents, in_features] -> [rows, agents / rows * batch, hidden_0]``."""
        batch, agents, features = x.shape
        rows = cast(StackedLinear, self.layers[0]).weight.shape[0]
        if features != self.in_features or agents % rows:
            raise ValueError(
                f"x.shape={tuple(x.shape)}: expected [batch, k * {rows}, {self.in_features}]"
                " (a multiple of the rows of weights in agents)"
            )
        return self.layers[0](x.transpose(0, 1).reshape(rows, -1, features))

    def after_first(self, h: Tensor, batch: int, agents: int) -> Tensor:
        """The rest of :meth:`forward` from the first layer's affine map ``h``
        (:meth:`first_affine`): ``[batch, agents, out_features]``."""
        for layer in self.layers[1:]:
            h = layer(self.activation(h))
        return h.reshape(agents, batch, self.out_features).transpose(0, 1)
