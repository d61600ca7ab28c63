"""Stacked per-agent actor: an MLP body and a distribution head over ``[0, 1]^act_dim``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import cached_property

import torch
from torch import Tensor

from uavcb.policies.heads import make_head
from uavcb.policies.stacked import StackedMLP, StackedModule

__all__ = ["StackedActor", "AgentLinearisation"]


class StackedActor(StackedModule):
    """Per-agent stochastic policies ``pi_i(a_i | o_i)`` with stacked weights.

    Agent ``i``'s parameters are row ``i`` of ``body`` and ``head`` parameters (see
    :class:`~uavcb.policies.stacked.StackedModule` for the flat per-agent layout used by the
    trust-region step). Distribution parameters are ``[batch, n_agents, act_dim, 2]``; store them
    detached as the old policy and pass them back to :meth:`kl`. For one agent's update,
    :class:`AgentLinearisation` evaluates agent ``i`` alone, with its Jacobian.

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
        head_options: Mapping[str, float | None] | None = None,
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

    @cached_property
    def _agent_layout(self) -> tuple[tuple[tuple[int, ...], tuple[int, ...], int], ...]:
        """``(shape, strides, offset)`` of each parameter in one agent's flat layout (head
        first; the shapes never change after construction). The MLP's biases are ``[1, out]``
        rows, which broadcast over a batch in ``baddbmm`` without an ``unsqueeze``."""
        layout, offset = [], 0
        for name, parameter in self.named_parameters():
            shape = tuple(parameter.shape[1:])
            if name.startswith("body.") and name.endswith(".bias"):
                shape = (1, *shape)
            strides = tuple(math.prod(shape[k + 1 :]) for k in range(len(shape)))
            layout.append((shape, strides, offset))
            offset += math.prod(shape)
        return tuple(layout)

    def split_agent_params(self, flat: Tensor) -> tuple[list[Tensor], list[tuple[Tensor, Tensor]]]:
        """Views of R rows' flat parameters (layout of
        :meth:`~uavcb.policies.stacked.StackedModule.flat_agent_params`), one ``as_strided`` call
        per parameter (the Fisher-vector products of a trust-region step split every vector).

        Args:
            flat: ``[R, n_agent_params]`` contiguous (may require gradients).

        Returns:
            The head's parameter rows ``[R, ...]`` and the MLP's ``(weight [R, in, out], bias
            [R, 1, out])`` layers (the bias a row that broadcasts over a batch).
        """
        size = self.n_agent_params
        if flat.dim() != 2 or flat.stride() != (size, 1):
            raise ValueError(
                f"flat must be a contiguous [R, {size}] tensor, got shape {tuple(flat.shape)} "
                f"and stride {flat.stride()}"
            )
        base, runs = flat.storage_offset(), flat.shape[0]
        views = [
            flat.as_strided((runs, *shape), (size, *strides), base + offset)
            for shape, strides, offset in self._agent_layout
        ]
        n_own = len(views) - 2 * len(self.body.layers)
        body = views[n_own:]
        return views[:n_own], list(zip(body[0::2], body[1::2], strict=True))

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


class AgentLinearisation:
    """One agent's policy in each of R runs on a fixed batch at flat parameters ``theta``, with
    its Jacobian.

    The trust-region step of agent ``i`` (HATRPO, paper Eq. 20-21) needs the distribution
    parameters ``p(theta) [R, batch, act_dim, 2]`` and products with their Jacobian
    ``J = dp / dtheta``: ``J v`` (forward mode) and ``J^T u`` (reverse mode). They are written out
    for the ReLU MLP (``h_k = relu(h_{k-1} W_k + b_k)``, so ``dh_k = m_k (h_{k-1} dW_k + db_k +
    dh_{k-1} W_k)`` with ``m_k`` the ReLU mask) and the head
    (:meth:`~uavcb.policies.heads.DistributionHead.agent_jvp`),
    on those rows' weights alone: no autograd graph and ~10 small batched matmuls per product,
    about half the cost of double back-propagation. The R runs (each its own agent, weights and
    batch) are the batch dimension of every matmul, so a run's numbers do not depend on the
    others. What every product of a conjugate gradient reuses
    is made once, on first use: the ReLU masks, the head's derivative, the transposed operands of
    the reverse pass and the flat buffer it writes into, so a product is its matmuls and a few
    element-wise calls, without views, transposes or concatenations of its own beyond one view
    per parameter of the vector. ``theta`` may require gradients: then ``params`` carries its
    autograd graph (for the KL-Hessian Fisher-vector product).

    Args:
        actor: the stacked actor (ReLU hidden layers).
        obs: ``[R, batch, obs_dim]`` each run's agent's observations.
        theta: ``[R, n_agent_params]`` those agents' flat parameters
            (:meth:`~uavcb.policies.stacked.StackedModule.flat_agent_params`).
    """

    def __init__(self, actor: StackedActor, obs: Tensor, theta: Tensor) -> None:
        self.actor, self.head = actor, actor.head
        self.own, self.layers = actor.split_agent_params(theta)
        self.inputs: list[Tensor] = []
        """Input of each layer, ``[R, batch, in_k]``."""
        h = obs
        for weight, bias in self.layers[:-1]:
            self.inputs.append(h)
            h = torch.relu(torch.baddbmm(bias, h, weight))
        self.inputs.append(h)
        weight, bias = self.layers[-1]
        self.raw = torch.baddbmm(bias, h, weight)
        """``[R, batch, n_inputs]`` MLP output."""
        self.params = self.head.agent_forward(self.raw, self.own)
        """``[R, batch, act_dim, 2]`` distribution parameters."""
        self._tangent_source: Tensor | None = None
        self._tangent_views: tuple[list[Tensor], list[tuple[Tensor, Tensor]]] = ([], [])

    @cached_property
    def masks(self) -> list[Tensor]:
        """ReLU mask of each hidden layer (0 or 1 in the float dtype), ``[R, batch, out_k]``."""
        return [(h > 0).to(h.dtype) for h in self.inputs[1:]]

    @cached_property
    def derivative(self) -> Tensor:
        """The head's derivative at ``raw``
        (:meth:`~uavcb.policies.heads.DistributionHead.agent_derivative`)."""
        return self.head.agent_derivative(self.raw, self.params)

    @cached_property
    def transposed(self) -> list[tuple[Tensor, Tensor]]:
        """``(h_{k-1}^T [R, in_k, batch], W_k^T [R, out_k, in_k])`` of each layer: the
        reverse-mode product's operands, as views made once."""
        return [
            (h.transpose(1, 2), weight.transpose(1, 2))
            for h, (weight, _) in zip(self.inputs, self.layers, strict=True)
        ]

    @cached_property
    def _vjp_buffer(self) -> tuple[Tensor, list[Tensor], list[tuple[Tensor, Tensor]]]:
        """The flat buffer :meth:`vjp` writes into, with its head and layer views."""
        raw = self.raw
        buffer = torch.empty(
            raw.shape[0], self.actor.n_agent_params, dtype=raw.dtype, device=raw.device
        )
        return (buffer, *self.actor.split_agent_params(buffer))

    def jvp(self, vector: Tensor) -> Tensor:
        """``J v``: ``[R, n_agent_params] -> [R, batch, act_dim, 2]`` (``vector`` contiguous).

        The views of ``vector``'s parameters are kept for the next call: a conjugate gradient
        passes its direction, a buffer it updates in place, to every product.
        """
        if vector is not self._tangent_source:
            self._tangent_source = vector
            self._tangent_views = self.actor.split_agent_params(vector)
        own_tangent, tangents = self._tangent_views
        (d_weight, d_bias), *deeper = tangents
        tangent = torch.baddbmm(d_bias, self.inputs[0], d_weight)
        for k, ((d_weight, d_bias), (weight, _)) in enumerate(
            zip(deeper, self.layers[1:], strict=True), start=1
        ):
            tangent = tangent * self.masks[k - 1]  # dh_{k-1}
            tangent = torch.baddbmm(d_bias, self.inputs[k], d_weight).baddbmm_(tangent, weight)
        return self.head.agent_jvp(self.derivative, tangent, own_tangent)

    def vjp(self, cotangent: Tensor) -> Tensor:
        """``J^T u``: ``[R, batch, act_dim, 2] -> [R, n_agent_params]`` (flat layout).

        The result is a buffer of this linearisation that the next call overwrites: clone it to
        keep it.
        """
        buffer, own_out, layers_out = self._vjp_buffer
        u, own_grads = self.head.agent_vjp(self.derivative, cotangent)
        for grad, out in zip(own_grads, own_out, strict=True):
            out.copy_(grad)
        for k in reversed(range(len(self.layers))):
            inputs_t, weight_t = self.transposed[k]
            weight_out, bias_out = layers_out[k]
            torch.sum(u, dim=1, keepdim=True, out=bias_out)
            torch.bmm(inputs_t, u, out=weight_out)
            if k:
                u = torch.bmm(u, weight_t).mul_(self.masks[k - 1])
        return buffer
