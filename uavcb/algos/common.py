"""Pieces shared by the on-policy learners: value normalisation, the clipped value loss,
per-agent gradient clipping and the critic update.

With one-slot episodes the return of agent i is its reward ``r_i``, so the value target is the
reward itself and the advantage is ``A_i = r_i - V_i(s_i)``.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor, nn

from uavcb.policies.stacked import StackedModule

__all__ = [
    "OPTIMIZERS",
    "ValueNormalizer",
    "clipped_value_loss",
    "clip_grad_norm_per_agent",
    "normalize_per_agent",
    "one_slot_advantages",
    "make_optimizer",
    "fit_critic",
]

OPTIMIZERS: dict[str, type[torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam,
    "sgd": torch.optim.SGD,
    "adagrad": torch.optim.Adagrad,
    "rmsprop": torch.optim.RMSprop,
}
"""Critic optimisers by name (paper Fig. 9a compares these four)."""


def make_optimizer(name: str, parameters: Any, lr: float) -> torch.optim.Optimizer:
    """The optimiser ``name`` (:data:`OPTIMIZERS`) over ``parameters`` with learning rate ``lr``."""
    if name not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {sorted(OPTIMIZERS)}, got {name!r}")
    return OPTIMIZERS[name](parameters, lr=lr)


class ValueNormalizer(nn.Module):
    """Per-agent running mean and variance of value targets (all targets seen so far).

    The critic regresses normalised targets ``(r - mean) / std``; values are mapped back with
    :meth:`denormalize`. Statistics merge exactly batch by batch (Chan et al.'s parallel
    variance), so they do not depend on batch boundaries.

    Args:
        n_agents: number of independent statistics.
        epsilon: floor of the standard deviation.
    """

    def __init__(self, n_agents: int, epsilon: float = 1e-5) -> None:
        super().__init__()
        self.epsilon = epsilon
        self.register_buffer("mean", torch.zeros(n_agents, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(n_agents, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, targets: Tensor) -> None:
        """Merge a batch of targets ``[B, n_agents]`` into the statistics."""
        batch = targets.to(torch.float64)
        n_b = float(batch.shape[0])
        mean_b = batch.mean(dim=0)
        m2_b = ((batch - mean_b) ** 2).sum(dim=0)
        total = self.count + n_b
        delta = mean_b - self.mean
        self.mean += delta * n_b / total
        self.m2 += m2_b + delta.square() * self.count * n_b / total
        self.count.fill_(float(total))

    @property
    def std(self) -> Tensor:
        """``[n_agents]`` standard deviation (float64)."""
        variance = self.m2 / self.count.clamp_min(1.0)
        return variance.sqrt().clamp_min(self.epsilon)

    def normalize(self, values: Tensor) -> Tensor:
        """``(values - mean) / std`` for ``[B, n_agents]``, in the dtype of ``values``."""
        return (values - self.mean.to(values)) / self.std.to(values)

    def denormalize(self, values: Tensor) -> Tensor:
        """``values * std + mean`` for ``[B, n_agents]``."""
        return values * self.std.to(values) + self.mean.to(values)


def one_slot_advantages(
    values: Tensor,
    returns: Tensor,
    normalizer: ValueNormalizer | None,
    normalize_advantages: bool,
) -> tuple[Tensor, Tensor]:
    """Advantages ``A = r - V`` of one-slot episodes and the critic's regression targets.

    The critic's values are mapped back with the statistics it was fit on, then the statistics
    absorb this batch and the targets are normalised with them (HARL's ValueNorm order).

    Args:
        values: ``[M, G]`` critic outputs (normalised scale when ``normalizer`` is given).
        returns: ``[M, G]`` returns (= rewards: one slot per episode).
        normalizer: value statistics, or None for unnormalised values.
        normalize_advantages: standardise the advantages over the batch, per column.

    Returns:
        ``(advantages, targets)``, both ``[M, G]``.
    """
    if normalizer is None:
        baseline, targets = values, returns
    else:
        baseline = normalizer.denormalize(values)
        normalizer.update(returns)
        targets = normalizer.normalize(returns)
    advantages = returns - baseline
    return (normalize_per_agent(advantages) if normalize_advantages else advantages), targets


def normalize_per_agent(advantages: Tensor, epsilon: float = 1e-8) -> Tensor:
    """Standardise ``[B, N]`` advantages over the batch, agent by agent."""
    mean = advantages.mean(dim=0, keepdim=True)
    std = advantages.std(dim=0, keepdim=True) if advantages.shape[0] > 1 else torch.ones_like(mean)
    return (advantages - mean) / (std + epsilon)


def clipped_value_loss(
    values: Tensor, old_values: Tensor, targets: Tensor, clip: float, huber_delta: float | None
) -> Tensor:
    """PPO-style clipped value loss (MAPPO, Yu et al. 2021), per agent.

    ``max(l(t - v), l(t - v_old - clip(v - v_old, -c, c)))`` with ``l`` the Huber loss of width
    ``huber_delta`` (or half the squared error when ``None``), averaged over the batch.

    Args:
        values: ``[B, N]`` current predictions.
        old_values: ``[B, N]`` predictions of the rollout-time critic.
        targets: ``[B, N]`` targets (same scale as the values).
        clip: value clip ``c`` (paper Table II: 0.2).

    Returns:
        ``[N]`` loss of each agent's critic.
    """
    clipped = old_values + (values - old_values).clamp(-clip, clip)

    def penalty(error: Tensor) -> Tensor:
        if huber_delta is None:
            return 0.5 * error.square()
        return nn.functional.huber_loss(
            error, torch.zeros_like(error), reduction="none", delta=huber_delta
        )

    return torch.maximum(penalty(targets - values), penalty(targets - clipped)).mean(dim=0)


@torch.no_grad()
def clip_grad_norm_per_agent(module: StackedModule, max_norm: float) -> Tensor:
    """Clip each agent's gradient (its rows of every stacked parameter) to ``max_norm``.

    A shared network (``n_agents == 1``) is clipped as a whole.

    Returns:
        ``[n_agents]`` gradient norms before clipping.
    """
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return torch.zeros(module.n_agents)
    squared = sum(g.reshape(module.n_agents, -1).square().sum(dim=-1) for g in grads)
    norms = squared.sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
    return norms


def fit_critic(
    critic: StackedModule,
    optimizer: torch.optim.Optimizer,
    state: Tensor,
    targets: Tensor,
    *,
    epochs: int,
    minibatches: int,
    value_clip: float,
    huber_delta: float | None,
    max_grad_norm: float,
    generator: torch.Generator,
) -> dict[str, float]:
    """Regress the critic on ``targets`` with the clipped value loss, agent by agent.

    Each agent's loss trains only its own rows of the stacked critic (a shared critic sums
    them), so one optimiser step updates every agent's critic independently.

    Args:
        critic: maps ``[B, N, S]`` states to ``[B, N]`` values.
        state: ``[B, N, S]`` global states.
        targets: ``[B, N]`` targets in the critic's (normalised) scale.
        epochs, minibatches: passes over the batch and minibatches per pass.
        generator: RNG of the minibatch shuffling.

    Returns:
        ``value_loss`` (last epoch, mean over agents) and ``critic_grad_norm``.
    """
    with torch.no_grad():
        old_values = critic(state)
    batch = state.shape[0]
    size = math.ceil(batch / minibatches)
    losses: list[float] = []
    norms: list[float] = []
    for _ in range(epochs):
        order = torch.randperm(batch, generator=generator, device=generator.device)
        order = order.to(state.device)
        losses.clear()
        for start in range(0, batch, size):
            index = order[start : start + size]
            values = critic(state[index])
            per_agent = clipped_value_loss(
                values, old_values[index], targets[index], value_clip, huber_delta
            )
            optimizer.zero_grad(set_to_none=True)
            per_agent.sum().backward()
            norms.append(float(clip_grad_norm_per_agent(critic, max_grad_norm).mean()))
            optimizer.step()
            losses.append(float(per_agent.detach().mean()))
    return {"value_loss": sum(losses) / len(losses), "critic_grad_norm": sum(norms) / len(norms)}
