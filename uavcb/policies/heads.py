"""Distribution heads over actions in ``[0, 1]^act_dim`` (Beta and Gaussian), one interface.

A head turns an actor MLP's raw output into distribution parameters and evaluates them. The
parameters of every head are one tensor ``[..., act_dim, 2]`` (Beta: ``(alpha, beta)``; Gaussian:
``(mean, std)``), so a learner stores them detached as the old policy and asks the same head for
``kl(old, new)``; no code outside a head needs to know which family it is. Action dimensions are
independent: log-densities, entropies and KLs are summed over ``act_dim``.

Heads are found by name in :data:`HEADS` (``"beta"`` for HATRPO-UCB, ``"gaussian"`` for HATRPO).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from uavcb.policies.sampling import sample_beta

__all__ = ["DistributionHead", "BetaHead", "GaussianHead", "HEADS", "make_head"]

ACTION_CENTRE = 0.5
"""Centre of the action box ``[0, 1]``: the Gaussian mean is ``ACTION_CENTRE + raw output``."""


class DistributionHead(nn.Module, ABC):
    """Distribution over ``[0, 1]^act_dim`` per agent, parameterised by an MLP output.

    Args:
        n_agents: number of agents with their own head parameters (``1``: shared by all).
        act_dim: action dimensions per agent.
    """

    def __init__(self, n_agents: int, act_dim: int) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.act_dim = act_dim

    @property
    @abstractmethod
    def n_inputs(self) -> int:
        """Number of MLP outputs per agent the head consumes."""

    @abstractmethod
    def forward(self, raw: Tensor) -> Tensor:
        """Distribution parameters from the MLP output.

        Args:
            raw: ``[batch, n_agents, n_inputs]`` MLP output.

        Returns:
            ``[batch, n_agents, act_dim, 2]`` distribution parameters.
        """

    @abstractmethod
    def log_prob(self, params: Tensor, actions: Tensor) -> Tensor:
        """Log-density of ``actions`` ``[..., act_dim]`` under ``params`` ``[..., act_dim, 2]``.

        Returns:
            ``[...]`` log-density summed over action dimensions [nats].
        """

    @abstractmethod
    def entropy(self, params: Tensor) -> Tensor:
        """Differential entropy ``[...]`` of ``params`` ``[..., act_dim, 2]`` [nats]."""

    @abstractmethod
    def mean(self, params: Tensor) -> Tensor:
        """Mean action ``[..., act_dim]``: the deterministic (evaluation) action."""

    @abstractmethod
    def sample(self, params: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Actions ``[..., act_dim]`` drawn from ``params`` with ``generator`` (no gradient)."""

    @abstractmethod
    def kl(self, old_params: Tensor, new_params: Tensor) -> Tensor:
        """Closed-form ``KL(old || new)`` ``[...]`` summed over action dimensions [nats].

        Differentiable twice in ``new_params`` (the Fisher-vector product needs the Hessian).
        """

    @abstractmethod
    def fisher(self, params: Tensor) -> Tensor:
        """Fisher information of the distribution in its parameters, ``[..., act_dim, 2, 2]``.

        Equal to the Hessian of ``kl(params, .)`` at ``params``: the trust-region step uses it in
        the Gauss-Newton form ``H = J^T F J`` of the Fisher-vector product.
        """

    @abstractmethod
    def agent_forward(self, raw: Tensor, own: Sequence[Tensor]) -> Tensor:
        """:meth:`forward` of one agent from its own parameter rows.

        Args:
            raw: ``[R, batch, n_inputs]`` the MLP output of one agent of each of R runs.
            own: those agents' rows ``[R, ...]`` of the head's parameters, in ``parameters()``
                order.

        Returns:
            ``[R, batch, act_dim, 2]`` distribution parameters.
        """

    @abstractmethod
    def agent_derivative(self, raw: Tensor, params: Tensor) -> Tensor:
        """What :meth:`agent_jvp` and :meth:`agent_vjp` need of the point ``raw``, computed once
        per linearisation (the Fisher-vector products of a trust-region step reuse it).

        Args:
            raw: ``[R, batch, n_inputs]`` the point; ``params`` its :meth:`agent_forward`.
        """

    @abstractmethod
    def agent_jvp(
        self, derivative: Tensor, raw_tangent: Tensor, own_tangent: Sequence[Tensor]
    ) -> Tensor:
        """Forward-mode derivative of :meth:`agent_forward`: ``[R, batch, act_dim, 2]``.

        Args:
            derivative: :meth:`agent_derivative` at the point.
            raw_tangent: ``[R, batch, n_inputs]`` tangent of ``raw``.
            own_tangent: tangents ``[R, ...]`` of the agents' head parameters.
        """

    @abstractmethod
    def agent_vjp(self, derivative: Tensor, cotangent: Tensor) -> tuple[Tensor, list[Tensor]]:
        """Reverse-mode derivative of :meth:`agent_forward` (``derivative``:
        :meth:`agent_derivative` at the point): cotangent ``[R, batch, act_dim, 2]`` ->
        (``[R, batch, n_inputs]`` cotangent of ``raw``, gradients ``[R, ...]`` of the agents'
        head parameters).
        """


def _log_beta_function(alpha: Tensor, beta: Tensor) -> Tensor:
    """``log B(alpha, beta) = lgamma(alpha) + lgamma(beta) - lgamma(alpha + beta)``."""
    return torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)


class BetaHead(DistributionHead):
    """Beta(alpha, beta) per action dimension, ``alpha, beta = softplus(raw + c) + 1 >= 1``.

    Paper Eq. 23 (``eq:Beta_distribution``), after Chou et al. (2017): the support is exactly the
    action box, and ``alpha, beta >= 1`` keeps the density bounded (unimodal or uniform). The raw
    output holds ``(alpha, beta)`` pairs interleaved per action dimension. The head has no
    parameters of its own (``n_agents`` is kept for the common constructor).

    Samples and evaluated actions are clamped to ``[eps, 1 - eps]``: a float sample can round to
    exactly 0 or 1, where ``log x`` or ``log(1 - x)`` is ``-inf`` for ``alpha`` or ``beta > 1``.

    The constant ``c`` sets the concentration ``alpha + beta`` at a zero raw output (the start of
    training, the output layer's gain being small): ``c = 0`` gives the paper's head,
    ``Beta(1 + ln 2, 1 + ln 2)`` (std 0.239); a larger ``init_concentration`` starts with less
    spread around the same mean 0.5 (e.g. 40: std 0.078), which in the displacement action mode
    is a warm start near "stay".

    Args:
        n_agents: number of agents.
        act_dim: action dimensions per agent.
        eps: clamp margin of actions inside ``(0, 1)``.
        init_concentration: ``alpha + beta`` at a zero raw output, > 2; ``None`` = the paper's
            ``2 + 2 ln 2``.
    """

    def __init__(
        self,
        n_agents: int,
        act_dim: int,
        *,
        eps: float = 1e-6,
        init_concentration: float | None = None,
    ) -> None:
        super().__init__(n_agents, act_dim)
        if not 0.0 < eps < 0.5:
            raise ValueError(f"eps={eps}: must lie in (0, 0.5)")
        if init_concentration is not None and not init_concentration > 2.0:
            raise ValueError(f"init_concentration={init_concentration}: must be > 2")
        self.eps = eps
        self.offset = (
            0.0 if init_concentration is None else math.log(math.expm1(init_concentration / 2 - 1))
        )
        """``c``: softplus(c) + 1 = init_concentration / 2."""

    @property
    def n_inputs(self) -> int:
        """Two raw outputs (alpha, beta) per action dimension."""
        return 2 * self.act_dim

    def _shifted(self, raw: Tensor) -> Tensor:
        """``raw + c``; the paper's head (c = 0) skips the add, which would run on every
        Fisher-vector product of the trust-region step."""
        return raw if self.offset == 0.0 else raw + self.offset

    def forward(self, raw: Tensor) -> Tensor:
        """``softplus(raw + c) + 1`` reshaped to ``[batch, n_agents, act_dim, 2]`` = (alpha,
        beta)."""
        return F.softplus(self._shifted(raw.unflatten(-1, (self.act_dim, 2)))) + 1.0

    def agent_forward(self, raw: Tensor, own: Sequence[Tensor]) -> Tensor:
        """As :meth:`forward` (the Beta head has no parameters of its own)."""
        return self(raw)

    def agent_derivative(self, raw: Tensor, params: Tensor) -> Tensor:
        """``sigmoid(raw + c)`` ``[R, batch, n_inputs]``: softplus' derivative, element by
        element."""
        return torch.sigmoid(self._shifted(raw))

    def agent_jvp(
        self, derivative: Tensor, raw_tangent: Tensor, own_tangent: Sequence[Tensor]
    ) -> Tensor:
        """``sigmoid(raw + c) * raw_tangent``."""
        return (derivative * raw_tangent).unflatten(-1, (self.act_dim, 2))

    def agent_vjp(self, derivative: Tensor, cotangent: Tensor) -> tuple[Tensor, list[Tensor]]:
        """``sigmoid(raw + c) * cotangent`` and no head parameters."""
        return derivative * cotangent.flatten(-2), []

    def log_prob(self, params: Tensor, actions: Tensor) -> Tensor:
        """``sum_d (alpha-1) log x + (beta-1) log(1-x) - log B(alpha, beta)``, ``x`` clamped."""
        alpha, beta = params.unbind(-1)
        x = actions.clamp(self.eps, 1.0 - self.eps)
        log_density = (
            (alpha - 1.0) * torch.log(x)
            + (beta - 1.0) * torch.log1p(-x)
            - _log_beta_function(alpha, beta)
        )
        return log_density.sum(-1)

    def entropy(self, params: Tensor) -> Tensor:
        """``sum_d log B - (a-1) psi(a) - (b-1) psi(b) + (a+b-2) psi(a+b)``."""
        alpha, beta = params.unbind(-1)
        entropy = (
            _log_beta_function(alpha, beta)
            - (alpha - 1.0) * torch.digamma(alpha)
            - (beta - 1.0) * torch.digamma(beta)
            + (alpha + beta - 2.0) * torch.digamma(alpha + beta)
        )
        return entropy.sum(-1)

    def mean(self, params: Tensor) -> Tensor:
        """``alpha / (alpha + beta)``, in ``(0, 1)``."""
        alpha, beta = params.unbind(-1)
        return alpha / (alpha + beta)

    def sample(self, params: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Gamma-ratio samples (:func:`~uavcb.policies.sampling.sample_beta`), clamped."""
        alpha, beta = params.unbind(-1)
        return sample_beta(alpha, beta, generator).clamp(self.eps, 1.0 - self.eps)

    def kl(self, old_params: Tensor, new_params: Tensor) -> Tensor:
        """``KL(Beta(a0, b0) || Beta(a1, b1))`` summed over dimensions.

        ``log B(a1, b1) - log B(a0, b0) + (a0 - a1) psi(a0) + (b0 - b1) psi(b0)
        + (a1 - a0 + b1 - b0) psi(a0 + b0)``.
        """
        alpha_old, beta_old = old_params.unbind(-1)
        alpha_new, beta_new = new_params.unbind(-1)
        kl = (
            _log_beta_function(alpha_new, beta_new)
            - _log_beta_function(alpha_old, beta_old)
            + (alpha_old - alpha_new) * torch.digamma(alpha_old)
            + (beta_old - beta_new) * torch.digamma(beta_old)
            + (alpha_new - alpha_old + beta_new - beta_old) * torch.digamma(alpha_old + beta_old)
        )
        return kl.sum(-1)

    def fisher(self, params: Tensor) -> Tensor:
        """``[[psi1(a) - psi1(a+b), -psi1(a+b)], [-psi1(a+b), psi1(b) - psi1(a+b)]]``."""
        alpha, beta = params.unbind(-1)
        total = torch.special.polygamma(1, alpha + beta)
        row_alpha = torch.stack((torch.special.polygamma(1, alpha) - total, -total), dim=-1)
        row_beta = torch.stack((-total, torch.special.polygamma(1, beta) - total), dim=-1)
        return torch.stack((row_alpha, row_beta), dim=-2)


class GaussianHead(DistributionHead):
    """Normal(mean, std) per action dimension with a state-independent learned std.

    ``mean = ACTION_CENTRE + raw`` (actions in action units; with the actor's small output gain the
    initial mean is the centre of the box) and ``std = exp(log_std)`` with ``log_std``
    ``[n_agents, act_dim]`` a parameter per agent and dimension. Samples are not clipped: the
    environment clips actions to ``[0, 1]``, and the density is that of the unclipped sample
    (conventional HATRPO; the bias this causes at the bounds is what the Beta head removes).

    Args:
        n_agents: number of agents (rows of ``log_std``; ``1``: shared by all).
        act_dim: action dimensions per agent.
        init_std: initial std [action units]; the default 0.25 is close to the std of the Beta
            head's initial Beta(1 + ln 2, 1 + ln 2), ``0.239``, so both heads start out exploring
            alike.
    """

    def __init__(self, n_agents: int, act_dim: int, *, init_std: float = 0.25) -> None:
        super().__init__(n_agents, act_dim)
        if init_std <= 0.0:
            raise ValueError(f"init_std={init_std}: must be > 0")
        self.log_std = nn.Parameter(torch.full((n_agents, act_dim), math.log(init_std)))

    @property
    def n_inputs(self) -> int:
        """One raw output (the mean offset) per action dimension."""
        return self.act_dim

    def forward(self, raw: Tensor) -> Tensor:
        """``(ACTION_CENTRE + raw, exp(log_std))`` stacked to ``[batch, agents, act_dim, 2]``
        (row ``k`` of ``log_std`` serves ``agents / n_agents`` consecutive agents, as the rows
        of :class:`~uavcb.policies.stacked.StackedMLP`)."""
        mean = ACTION_CENTRE + raw
        std, per_row = self.log_std.exp(), mean.shape[-2] // self.n_agents
        if per_row > 1:  # a shared row's std for each of its agents (no copy when one each)
            std = std.repeat_interleave(per_row, dim=0)
        return torch.stack((mean, std.expand_as(mean)), dim=-1)

    def agent_forward(self, raw: Tensor, own: Sequence[Tensor]) -> Tensor:
        """``(ACTION_CENTRE + raw, exp(log_std_i))`` for the agents' ``log_std_i = own[0]``
        ``[R, act_dim]``."""
        mean = ACTION_CENTRE + raw
        return torch.stack((mean, own[0].exp().unsqueeze(1).expand_as(mean)), dim=-1)

    def agent_derivative(self, raw: Tensor, params: Tensor) -> Tensor:
        """The std ``[R, batch, act_dim]`` (``d std / d log_std``; the mean's derivative is 1)."""
        return params[..., 1]

    def agent_jvp(
        self, derivative: Tensor, raw_tangent: Tensor, own_tangent: Sequence[Tensor]
    ) -> Tensor:
        """``(raw_tangent, std * log_std_tangent)``."""
        return torch.stack((raw_tangent, derivative * own_tangent[0].unsqueeze(1)), dim=-1)

    def agent_vjp(self, derivative: Tensor, cotangent: Tensor) -> tuple[Tensor, list[Tensor]]:
        """Mean cotangent to ``raw``; ``sum_batch cotangent_std * std`` to ``log_std_i``."""
        return cotangent[..., 0], [(cotangent[..., 1] * derivative).sum(dim=1)]

    def log_prob(self, params: Tensor, actions: Tensor) -> Tensor:
        """``sum_d -(x - mu)^2 / (2 sigma^2) - log sigma - log(2 pi) / 2``."""
        mean, std = params.unbind(-1)
        log_density = (
            -0.5 * ((actions - mean) / std) ** 2 - torch.log(std) - 0.5 * math.log(2.0 * math.pi)
        )
        return log_density.sum(-1)

    def entropy(self, params: Tensor) -> Tensor:
        """``sum_d log sigma + log(2 pi e) / 2``."""
        _, std = params.unbind(-1)
        return (torch.log(std) + 0.5 * math.log(2.0 * math.pi * math.e)).sum(-1)

    def mean(self, params: Tensor) -> Tensor:
        """The mean ``mu`` (may leave ``[0, 1]``; the environment clips)."""
        return params[..., 0]

    def sample(self, params: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """``mu + sigma z``, ``z ~ N(0, 1)`` from ``generator``; unclipped."""
        mean, std = params.detach().unbind(-1)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        return mean + std * noise

    def kl(self, old_params: Tensor, new_params: Tensor) -> Tensor:
        """``sum_d log(s1 / s0) + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2``."""
        mean_old, std_old = old_params.unbind(-1)
        mean_new, std_new = new_params.unbind(-1)
        kl = (
            torch.log(std_new / std_old)
            + (std_old**2 + (mean_old - mean_new) ** 2) / (2.0 * std_new**2)
            - 0.5
        )
        return kl.sum(-1)

    def fisher(self, params: Tensor) -> Tensor:
        """``diag(1 / sigma^2, 2 / sigma^2)`` in (mean, std)."""
        _, std = params.unbind(-1)
        inverse_variance = std.pow(-2)
        zero = torch.zeros_like(std)
        return torch.stack(
            (
                torch.stack((inverse_variance, zero), dim=-1),
                torch.stack((zero, 2.0 * inverse_variance), dim=-1),
            ),
            dim=-2,
        )


HEADS: dict[str, type[DistributionHead]] = {"beta": BetaHead, "gaussian": GaussianHead}
"""Distribution heads by config name."""


def make_head(name: str, n_agents: int, act_dim: int, **options: float | None) -> DistributionHead:
    """The head registered as ``name``, built with its keyword ``options`` (e.g. ``init_std``).

    Raises:
        ValueError: ``name`` is not in :data:`HEADS`.
    """
    if name not in HEADS:
        raise ValueError(f"head={name!r}: expected one of {sorted(HEADS)}")
    return HEADS[name](n_agents, act_dim, **options)
