"""Trust-region maths of (HA)TRPO: conjugate gradient, Fisher-vector product, natural step and
backtracking line search, as pure functions on flat parameter vectors.

Paper Eq. 20 (``eq:closed_form_policy_update_of_HATRPO``): agent ``i`` moves from ``theta`` to

    theta + alpha^j sqrt(2 delta / (g^T H^-1 g)) H^-1 g,

with ``g`` the surrogate gradient (Eq. 21-22), ``H`` the Hessian of the mean KL at the old policy
(the Fisher information), ``H^-1 g`` solved by conjugate gradient on Hessian-vector products and
``alpha^j`` the first fraction of the backtracking line search that keeps the mean KL under
``delta`` and improves the surrogate enough.

Parameters may be the stacked tensors of all agents: a ``flatten`` callable (for agent ``i``,
``functools.partial(uavcb.policies.stacked.agent_rows, agent=i)``) selects the flat sub-vector
that is updated, so gradients and Fisher-vector products live in that agent's parameter space.
HATRPO evaluates agent ``i`` alone on its own flat vector
(:class:`~uavcb.policies.actor.AgentLinearisation`): each Fisher-vector product then costs one
agent's network instead of all of them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = [
    "flat_concat",
    "flat_grad",
    "conjugate_gradient",
    "fisher_vector_product",
    "gauss_newton_fvp",
    "natural_step",
    "LineSearchResult",
    "backtracking_line_search",
]

Flatten = Callable[[Sequence[Tensor]], Tensor]
"""Maps tensors shaped like ``params`` (their gradients) to the flat vector being optimised."""


def flat_concat(tensors: Iterable[Tensor]) -> Tensor:
    """All elements of ``tensors``, flattened and concatenated: ``[sum of numel]``."""
    return torch.cat([tensor.reshape(-1) for tensor in tensors])


def flat_grad(
    output: Tensor,
    params: Sequence[Tensor],
    flatten: Flatten = flat_concat,
    *,
    create_graph: bool = False,
    retain_graph: bool | None = None,
) -> Tensor:
    """Gradient of the scalar ``output`` with respect to ``params``, flattened by ``flatten``.

    Parameters that ``output`` does not depend on get zero gradient.

    Args:
        output: scalar tensor.
        params: leaf tensors ``output`` is differentiated against.
        flatten: selection of the optimised flat vector from gradients shaped like ``params``.
        create_graph: keep the graph of the gradient (for a second derivative).
        retain_graph: keep the graph of ``output`` (default: ``create_graph``).

    Returns:
        ``[n_params]`` flat gradient (``n_params`` is the length ``flatten`` produces).
    """
    grads = torch.autograd.grad(
        output, params, create_graph=create_graph, retain_graph=retain_graph, materialize_grads=True
    )
    return flatten(grads)


CG_RESIDUAL_TOL = 1e-10
"""Default stopping threshold of :func:`conjugate_gradient` on the squared residual norm."""


def conjugate_gradient(
    fvp: Callable[[Tensor], Tensor],
    b: Tensor,
    iterations: int = 10,
    residual_tol: float = CG_RESIDUAL_TOL,
) -> Tensor:
    """Solve ``F x = b`` for symmetric positive-definite ``F`` given only products ``F v``.

    Hestenes-Stiefel conjugate gradient from ``x = 0``; stops after ``iterations`` products or
    when the squared residual norm ``||b - F x||^2`` falls to ``residual_tol``.

    Args:
        fvp: ``v [n] -> F v [n]``.
        b: ``[n]`` right-hand side.
        iterations: maximum number of matrix-vector products.
        residual_tol: stopping threshold on the squared residual norm.

    Returns:
        ``[n]`` approximate solution ``x`` (exact after ``n`` iterations in exact arithmetic).
    """
    return _conjugate_gradient(fvp, b, iterations, residual_tol)[0]


def _conjugate_gradient(
    fvp: Callable[[Tensor], Tensor], b: Tensor, iterations: int, residual_tol: float
) -> tuple[Tensor, Tensor]:
    """:func:`conjugate_gradient` returning ``(x, r)`` with the residual ``r = b - F x``."""
    x = torch.zeros_like(b)
    residual = b.clone()
    direction = b.clone()
    residual_sq = torch.dot(residual, residual)
    for _ in range(iterations):
        if float(residual_sq) <= residual_tol:
            break
        f_direction = fvp(direction)
        alpha = residual_sq / torch.dot(direction, f_direction)
        x = x + alpha * direction
        residual = residual - alpha * f_direction
        residual_sq_new = torch.dot(residual, residual)
        direction = residual + (residual_sq_new / residual_sq) * direction
        residual_sq = residual_sq_new
    return x, residual


def fisher_vector_product(
    kl: Tensor,
    params: Sequence[Tensor],
    damping: float,
    flatten: Flatten = flat_concat,
) -> Callable[[Tensor], Tensor]:
    """Damped Fisher-vector product ``v -> (H + damping I) v`` by double backpropagation.

    ``H = d^2 kl / d theta^2`` at the old policy, where ``kl`` is the mean
    ``KL(pi_old || pi_theta)`` evaluated at ``theta = theta_old``: there its gradient vanishes and
    its Hessian is the Fisher information of the policy. The gradient graph of ``kl`` is built
    once here; each product is one more backward pass through it, ``H v = d (grad kl . v) /
    d theta``. Damping (HARL uses 0.1) keeps the conjugate gradient well posed where ``H`` is
    singular.

    Args:
        kl: scalar mean KL with its autograd graph to ``params``.
        params: leaf tensors the policy depends on.
        damping: Tikhonov term added to ``H``, ``>= 0``.
        flatten: selection of the optimised flat vector (e.g. one agent's rows).

    Returns:
        ``v [n] -> (H + damping I) v [n]`` in the flat space of ``flatten``.
    """
    if damping < 0.0:
        raise ValueError(f"damping={damping}: must be >= 0")
    kl_grad = flat_grad(kl, params, flatten, create_graph=True)

    def fvp(vector: Tensor) -> Tensor:
        hessian_vector = torch.autograd.grad(
            kl_grad @ vector, params, retain_graph=True, materialize_grads=True
        )
        return flatten(hessian_vector) + damping * vector

    return fvp


def gauss_newton_fvp(
    jvp: Callable[[Tensor], Tensor],
    vjp: Callable[[Tensor], Tensor],
    fisher: Tensor,
    damping: float,
) -> Callable[[Tensor], Tensor]:
    """Damped Fisher-vector product in Gauss-Newton form, ``v -> (J^T F J / B + damping I) v``.

    At the old policy the Hessian of the mean KL is exactly ``J^T F J / B``, with ``J`` the
    Jacobian of the distribution parameters with respect to the network parameters and ``F`` the
    distribution's Fisher information (closed form,
    :meth:`~uavcb.policies.heads.DistributionHead.fisher`). The product needs one forward-mode
    and one reverse-mode product with ``J``
    (:class:`~uavcb.policies.actor.AgentLinearisation`) instead of a second derivative of the KL,
    which for the Beta head runs through digamma/trigamma graphs: the same matrix at a fraction
    of the cost.

    Args:
        jvp: ``v [n] -> J v [B, ..., 2]``.
        vjp: ``u [B, ..., 2] -> J^T u [n]``.
        fisher: ``[B, ..., 2, 2]`` Fisher information at the old distribution parameters.
        damping: Tikhonov term, ``>= 0``.

    Returns:
        ``v [n] -> (H + damping I) v [n]``.
    """
    if damping < 0.0:
        raise ValueError(f"damping={damping}: must be >= 0")
    weight = fisher / fisher.shape[0]  # F / B
    # a 0-dim tensor: a Python float would be wrapped and converted on every product
    damping_scalar = torch.tensor(damping, dtype=fisher.dtype, device=fisher.device)

    def fvp(vector: Tensor) -> Tensor:
        jacobian_vector = jvp(vector)  # J v
        # F J v / B: 2 x 2 blocks, as a broadcast product (a batched matmul is ~5x slower)
        weighted = (weight * jacobian_vector.unsqueeze(-2)).sum(dim=-1)
        return vjp(weighted) + damping_scalar * vector  # J^T F J v / B + damping v

    return fvp


def natural_step(
    gradient: Tensor,
    fvp: Callable[[Tensor], Tensor],
    max_kl: float,
    cg_iterations: int = 10,
) -> Tensor:
    """Full natural-gradient step of Eq. 20 (before the line search).

    ``s = F^-1 g`` by conjugate gradient, scaled to ``sqrt(2 delta / (s^T F s)) s`` so that the
    quadratic KL model ``s^T F s / 2`` of the step equals ``delta``. A zero gradient gives a zero
    step.

    Args:
        gradient: ``[n]`` surrogate gradient ``g`` (ascent direction).
        fvp: ``v -> F v`` (e.g. from :func:`fisher_vector_product`).
        max_kl: trust-region radius ``delta`` [nats].
        cg_iterations: conjugate-gradient iterations.

    Returns:
        ``[n]`` step in parameter space.
    """
    direction, residual = _conjugate_gradient(fvp, gradient, cg_iterations, CG_RESIDUAL_TOL)
    curvature = direction @ (gradient - residual)  # s^T F s, as F s = g - r: no extra product
    scale = torch.sqrt(2.0 * max_kl / curvature.clamp_min(torch.finfo(curvature.dtype).tiny))
    return scale * direction


@dataclass(frozen=True)
class LineSearchResult:
    """Outcome of :func:`backtracking_line_search`."""

    accepted: bool
    """Whether a fraction of the step was accepted."""
    params: Tensor
    """``[n]`` parameters to load: the accepted candidate, or the old vector itself."""
    step_fraction: float
    """Accepted fraction ``alpha^j`` of the full step (0 when rejected)."""
    improvement: float
    """Surrogate increase of ``params`` over the old parameters (0 when rejected)."""
    kl: float
    """Mean KL of ``params`` from the old policy [nats] (0 when rejected)."""


def backtracking_line_search(
    evaluate: Callable[[Tensor], tuple[Tensor | float, Tensor | float]],
    params_flat_old: Tensor,
    full_step: Tensor,
    expected_improvement: Tensor | float,
    max_kl: float,
    *,
    steps: int = 10,
    accept_ratio: float = 0.5,
    decay: float = 0.5,
    surrogate_old: float | None = None,
) -> LineSearchResult:
    """First acceptable fraction ``decay^j``, ``j = 0 .. steps-1``, of ``full_step``.

    A candidate ``params_flat_old + decay^j full_step`` is accepted when its mean KL is at most
    ``max_kl``, its actual surrogate improvement is positive and exceeds ``accept_ratio`` times
    the linearly expected one, ``decay^j expected_improvement`` (for a positive expectation this
    is TRPO's test ``actual / expected > accept_ratio``; a zero step is never accepted).

    ``evaluate`` may load its argument into a model; afterwards the caller loads
    ``result.params``, which on rejection is ``params_flat_old`` itself, so the old parameters
    come back bit for bit.

    Args:
        evaluate: ``params [n] -> (surrogate, mean KL from the old policy)``, scalars.
        params_flat_old: ``[n]`` current parameters.
        full_step: ``[n]`` step from :func:`natural_step`.
        expected_improvement: ``g . full_step``, first-order surrogate gain of the full step.
        max_kl: trust-region radius ``delta`` [nats].
        steps: number of fractions tried.
        accept_ratio: minimum ratio of actual to expected improvement.
        decay: ratio of consecutive fractions, in ``(0, 1)``.
        surrogate_old: the surrogate at ``params_flat_old`` if known (else one more evaluation).

    Returns:
        The accepted candidate, or the old parameters with ``accepted=False``.
    """
    if not 0.0 < decay < 1.0:
        raise ValueError(f"decay={decay}: must lie in (0, 1)")
    if surrogate_old is None:
        surrogate_old = float(evaluate(params_flat_old)[0])
    expected = float(expected_improvement)
    for j in range(steps):
        fraction = decay**j
        candidate = params_flat_old + fraction * full_step
        surrogate, kl = evaluate(candidate)
        improvement = float(surrogate) - surrogate_old
        if (
            float(kl) <= max_kl
            and improvement > 0.0
            and improvement > accept_ratio * fraction * expected
        ):
            return LineSearchResult(True, candidate, fraction, improvement, float(kl))
    return LineSearchResult(False, params_flat_old, 0.0, 0.0, 0.0)
