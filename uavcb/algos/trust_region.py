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

R runs trained at once (one agent of each) solve R independent problems in one call: vectors
are ``[R, n]``, scalars ``[R]``. The conjugate gradient and the line search run a fixed number of
iterations at most, each run masked once it is done (converged, or its step accepted), and stop
early only when every run is done; a run's numbers are those it would get alone (its dot
products are BLAS dots of its own rows, :func:`row_dot`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = [
    "flat_concat",
    "flat_grad",
    "row_dot",
    "per_row",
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


def row_dot(a: Tensor, b: Tensor) -> Tensor:
    """``[R]`` dot products of the rows of ``a`` and ``b`` ``[R, n]`` (contiguous): one BLAS
    dot per row, so that a run's numbers do not depend on whether it trains alone."""
    return _row_dots(a, b).view(-1)


def _row_dots(a: Tensor, b: Tensor) -> Tensor:
    """``[R, 1]`` dot products of the rows of ``a`` and ``b`` ``[R, n]`` (contiguous).

    One BLAS dot per row: a batched reduction sums in another order, and a run's numbers would
    then depend on whether it trains alone (docs/assumptions.md).
    """
    if a.shape[0] == 1:  # one run: no unbind and stack around its dot
        return torch.dot(a.view(-1), b.view(-1)).view(1, 1)
    return torch.stack([torch.dot(row_a, row_b) for row_a, row_b in zip(a, b, strict=True)]).view(
        -1, 1
    )


def conjugate_gradient(
    fvp: Callable[[Tensor], Tensor],
    b: Tensor,
    iterations: int = 10,
    residual_tol: float = CG_RESIDUAL_TOL,
) -> Tensor:
    """Solve ``F_r x_r = b_r`` for R symmetric positive-definite ``F_r`` given only products.

    Hestenes-Stiefel conjugate gradient from ``x = 0``, row by row; a row stops after
    ``iterations`` products or when its squared residual norm ``||b - F x||^2`` falls to
    ``residual_tol`` (later products leave it unchanged).

    Args:
        fvp: ``v [R, n] -> F v [R, n]`` (row ``r`` is ``F_r v_r``).
        b: ``[R, n]`` right-hand sides.
        iterations: maximum number of matrix-vector products.
        residual_tol: stopping threshold on the squared residual norm.

    Returns:
        ``[R, n]`` approximate solutions ``x`` (exact after ``n`` iterations in exact arithmetic).
    """
    return _conjugate_gradient(fvp, b, iterations, residual_tol)[0]


def _conjugate_gradient(
    fvp: Callable[[Tensor], Tensor], b: Tensor, iterations: int, residual_tol: float
) -> tuple[Tensor, Tensor]:
    """:func:`conjugate_gradient` returning ``(x, r)`` with the residuals ``r = b - F x``.

    ``x``, ``r`` and the direction are updated in place while every row is active (the usual
    case; one run always is): the masked updates, ``torch.where`` on each, are needed only once
    some rows have converged. Both give the same numbers.
    """
    x = torch.zeros_like(b)
    residual = b.clone()
    direction = b.clone()
    residual_sq = _row_dots(residual, residual)  # [R, 1]
    for _ in range(iterations):
        active = [value > residual_tol for (value,) in residual_sq.tolist()]
        if not any(active):
            break
        f_direction = fvp(direction)
        alpha = residual_sq / _row_dots(direction, f_direction)  # [R, 1]
        if all(active):
            x.add_(alpha * direction)
            residual.sub_(alpha * f_direction)
            residual_sq_new = _row_dots(residual, residual)
            direction.mul_(residual_sq_new / residual_sq).add_(residual)
            residual_sq = residual_sq_new
            continue
        mask = torch.tensor(active, device=b.device).unsqueeze(-1)  # [R, 1]
        x = torch.where(mask, x + alpha * direction, x)
        new_residual = residual - alpha * f_direction
        residual_sq_new = _row_dots(new_residual, new_residual)
        direction.copy_(
            torch.where(mask, direction * (residual_sq_new / residual_sq) + new_residual, direction)
        )
        residual.copy_(torch.where(mask, new_residual, residual))
        residual_sq = torch.where(mask, residual_sq_new, residual_sq)
    return x, residual


def per_row(value: float | Tensor, like: Tensor) -> float | Tensor:
    """A coefficient of the rows ``[R, ...]``: a float as it is, each run's ``[R]`` as ``[R, 1]``
    in ``like``'s dtype and device."""
    if isinstance(value, Tensor):
        return value.to(dtype=like.dtype, device=like.device).unsqueeze(-1)
    return value


def _check_damping(damping: float | Tensor) -> None:
    if bool((torch.as_tensor(damping) < 0.0).any()):
        raise ValueError(f"damping={damping}: must be >= 0")


def fisher_vector_product(
    kl: Tensor,
    params: Sequence[Tensor],
    damping: float | Tensor,
    flatten: Flatten = flat_concat,
) -> Callable[[Tensor], Tensor]:
    """Damped Fisher-vector product ``v -> (H + damping I) v`` by double backpropagation.

    ``H = d^2 kl / d theta^2`` at the old policy, where ``kl`` is the mean
    ``KL(pi_old || pi_theta)`` evaluated at ``theta = theta_old`` (the sum of R runs' mean KLs,
    whose Hessian is block diagonal: one block per run): there its gradient vanishes and
    its Hessian is the Fisher information of the policy. The gradient graph of ``kl`` is built
    once here; each product is one more backward pass through it, ``H v = d (grad kl . v) /
    d theta``. Damping (HARL uses 0.1) keeps the conjugate gradient well posed where ``H`` is
    singular.

    Args:
        kl: scalar mean KL with its autograd graph to ``params``.
        params: leaf tensors the policy depends on.
        damping: Tikhonov term added to ``H``, ``>= 0``, or each run's ``[R]`` (rows ``[R, n]``).
        flatten: selection of the optimised flat vector (e.g. one agent's rows).

    Returns:
        ``v -> (H + damping I) v`` in the flat space of ``flatten`` (any shape it produces).
    """
    _check_damping(damping)
    kl_grad = flat_grad(kl, params, flatten, create_graph=True)
    damping = per_row(damping, kl_grad)

    def fvp(vector: Tensor) -> Tensor:
        hessian_vector = torch.autograd.grad(
            (kl_grad * vector).sum(), params, retain_graph=True, materialize_grads=True
        )
        return flatten(hessian_vector) + damping * vector

    return fvp


def gauss_newton_fvp(
    jvp: Callable[[Tensor], Tensor],
    vjp: Callable[[Tensor], Tensor],
    fisher: Tensor,
    damping: float | Tensor,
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
        jvp: ``v [R, n] -> J v [R, B, A, 2]``.
        vjp: ``u [R, B, A, 2] -> J^T u [R, n]``.
        fisher: ``[R, B, A, 2, 2]`` Fisher information at the old distribution parameters.
        damping: Tikhonov term, ``>= 0``, or each run's ``[R]``.

    Returns:
        ``v [R, n] -> (H + damping I) v [R, n]``.
    """
    _check_damping(damping)
    weight = fisher / fisher.shape[1]  # F / B
    # a tensor: a Python float would be wrapped and converted on every product
    damping_scalar = (
        per_row(damping, fisher)
        if isinstance(damping, Tensor)
        else torch.tensor(damping, dtype=fisher.dtype, device=fisher.device)
    )

    def fvp(vector: Tensor) -> Tensor:
        jacobian_vector = jvp(vector)  # J v
        # F J v / B: 2 x 2 blocks, as a broadcast product (a batched matmul is ~5x slower)
        weighted = (weight * jacobian_vector.unsqueeze(-2)).sum(dim=-1)
        return vjp(weighted) + damping_scalar * vector  # J^T F J v / B + damping v

    return fvp


def natural_step(
    gradient: Tensor,
    fvp: Callable[[Tensor], Tensor],
    max_kl: float | Tensor,
    cg_iterations: int = 10,
) -> Tensor:
    """Full natural-gradient steps of Eq. 20 (before the line search), one per row.

    ``s = F^-1 g`` by conjugate gradient, scaled to ``sqrt(2 delta / (s^T F s)) s`` so that the
    quadratic KL model ``s^T F s / 2`` of the step equals ``delta``. A zero gradient gives a zero
    step.

    Args:
        gradient: ``[R, n]`` surrogate gradients ``g`` (ascent directions).
        fvp: ``v -> F v`` (e.g. from :func:`gauss_newton_fvp`), ``[R, n] -> [R, n]``.
        max_kl: trust-region radius ``delta`` [nats], or each row's ``[R]``.
        cg_iterations: conjugate-gradient iterations.

    Returns:
        ``[R, n]`` steps in parameter space.
    """
    direction, residual = _conjugate_gradient(fvp, gradient, cg_iterations, CG_RESIDUAL_TOL)
    curvature = row_dot(direction, gradient - residual)  # s^T F s, as F s = g - r
    radius = max_kl if isinstance(max_kl, float) else max_kl.to(curvature.dtype)
    scale = torch.sqrt(2.0 * radius / curvature.clamp_min(torch.finfo(curvature.dtype).tiny))
    return scale.unsqueeze(-1) * direction


@dataclass(frozen=True)
class LineSearchResult:
    """Outcome of :func:`backtracking_line_search`, one entry per run."""

    accepted: Tensor
    """``[R]`` bool: whether a fraction of the run's step was accepted."""
    params: Tensor
    """``[R, n]`` parameters to load: the accepted candidate, or the old row itself."""
    step_fraction: Tensor
    """``[R]`` float64: accepted fraction ``alpha^j`` of the full step (0 when rejected)."""
    improvement: Tensor
    """``[R]`` float64: surrogate increase of ``params`` over the old parameters (0 when
    rejected)."""
    kl: Tensor
    """``[R]`` float64: mean KL of ``params`` from the old policy [nats] (0 when rejected)."""
    tried: int
    """Candidates evaluated (the fractions up to the last run's acceptance, or ``steps``)."""
    accepted_at: Tensor
    """``[R]`` long: the index ``j`` of the run's accepted candidate among the ``tried`` ones
    (fraction ``decay^j``), -1 when rejected; what ``evaluate`` computed for it need not be
    computed again."""


def backtracking_line_search(
    evaluate: Callable[[Tensor], tuple[Tensor, Tensor]],
    params_flat_old: Tensor,
    full_step: Tensor,
    expected_improvement: Tensor,
    max_kl: float | Tensor,
    *,
    steps: int = 10,
    accept_ratio: float | Tensor = 0.5,
    decay: float | Tensor = 0.5,
    surrogate_old: Tensor | None = None,
) -> LineSearchResult:
    """First acceptable fraction ``decay^j``, ``j = 0 .. steps-1``, of each run's ``full_step``.

    A candidate ``params_flat_old + decay^j full_step`` is accepted when its mean KL is at most
    ``max_kl``, its actual surrogate improvement is positive and exceeds ``accept_ratio`` times
    the linearly expected one, ``decay^j expected_improvement`` (for a positive expectation this
    is TRPO's test ``actual / expected > accept_ratio``; a zero step is never accepted). The
    tests are made in float64 on the (float32 or float64) surrogates and KLs. Each run keeps its
    first accepted fraction; the search stops once every run has one.

    ``evaluate`` may load its argument into a model; afterwards the caller loads
    ``result.params``, whose rejected rows are ``params_flat_old``'s, bit for bit.

    Args:
        evaluate: ``params [R, n] -> (surrogate [R], mean KL from the old policy [R])``.
        params_flat_old: ``[R, n]`` current parameters.
        full_step: ``[R, n]`` steps from :func:`natural_step`.
        expected_improvement: ``[R]`` ``g . full_step``, first-order surrogate gain of the full
            steps.
        max_kl: trust-region radius ``delta`` [nats], or each run's ``[R]`` (float64).
        steps: number of fractions tried.
        accept_ratio: minimum ratio of actual to expected improvement, or each run's ``[R]``.
        decay: ratio of consecutive fractions, in ``(0, 1)``, or each run's ``[R]``.
        surrogate_old: ``[R]`` the surrogates at ``params_flat_old`` if known (else one more
            evaluation).

    Returns:
        Each run's accepted candidate, or its old parameters with ``accepted`` False.
    """
    decays = torch.as_tensor(decay)
    if not bool(((decays > 0.0) & (decays < 1.0)).all()):
        raise ValueError(f"decay={decay}: must lie in (0, 1)")
    if surrogate_old is None:
        surrogate_old = evaluate(params_flat_old)[0]
    base = surrogate_old.double()
    expected = expected_improvement.double()
    zeros = torch.zeros_like(base)
    accepted = torch.zeros_like(base, dtype=torch.bool)
    params = params_flat_old
    fraction_of, improvement_of, kl_of = zeros, zeros, zeros
    accepted_at = torch.full_like(base, -1, dtype=torch.long)
    tried = 0
    for j in range(steps):
        fraction = decay**j  # or each run's [R]
        candidate = params_flat_old + per_row(fraction, full_step) * full_step
        surrogate, kl = evaluate(candidate)
        tried += 1
        improvement = surrogate.double() - base
        kl = kl.double()
        new = (
            ~accepted
            & (kl <= max_kl)
            & (improvement > 0.0)
            & (improvement > accept_ratio * fraction * expected)
        )
        params = torch.where(new.unsqueeze(-1), candidate, params)
        fraction_of = torch.where(new, fraction, fraction_of)
        improvement_of = torch.where(new, improvement, improvement_of)
        kl_of = torch.where(new, kl, kl_of)
        accepted_at = torch.where(new, j, accepted_at)
        accepted = accepted | new
        if bool(accepted.all()):
            break
    return LineSearchResult(
        accepted, params, fraction_of, improvement_of, kl_of, tried, accepted_at
    )
