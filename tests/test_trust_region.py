"""Trust-region maths of ``uavcb.algos.trust_region`` against explicit linear algebra."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from torch.func import functional_call

from uavcb.algos.trust_region import (
    backtracking_line_search,
    conjugate_gradient,
    fisher_vector_product,
    gauss_newton_fvp,
    natural_step,
)
from uavcb.policies import HEADS, AgentLinearisation, StackedActor, agent_rows

DTYPE = torch.float64


def _spd(dim: int, low: float, high: float, seed: int) -> torch.Tensor:
    """Random symmetric positive-definite matrix with eigenvalues spread over ``[low, high]``."""
    generator = torch.Generator().manual_seed(seed)
    q, _ = torch.linalg.qr(torch.randn(dim, dim, generator=generator, dtype=DTYPE))
    eigenvalues = torch.linspace(low, high, dim, dtype=DTYPE)
    return q @ torch.diag(eigenvalues) @ q.T


@pytest.mark.parametrize(
    ("low", "high", "iterations"), [(0.1, 10.0, 20), (1.0, 2.0, 10)], ids=["cond100", "cond2"]
)
def test_conjugate_gradient_solves_spd_system(low: float, high: float, iterations: int) -> None:
    a = _spd(20, low, high, seed=0)
    b = torch.randn(3, 20, generator=torch.Generator().manual_seed(1), dtype=DTYPE)
    x = conjugate_gradient(lambda v: v @ a.T, b, iterations=iterations)
    for row_x, row_b in zip(x, b, strict=True):
        assert torch.linalg.norm(a @ row_x - row_b) <= 1e-6 * torch.linalg.norm(row_b)
        alone = conjugate_gradient(lambda v: v @ a.T, row_b[None], iterations=iterations)
        torch.testing.assert_close(alone[0], row_x, rtol=1e-12, atol=1e-15)


def test_conjugate_gradient_of_zero_is_zero() -> None:
    a = _spd(5, 1.0, 2.0, seed=0)
    b = torch.zeros(2, 5, dtype=DTYPE)
    b[1, 0] = 1.0  # a converged row stays put while the other iterates
    x = conjugate_gradient(lambda v: v @ a.T, b)
    assert torch.count_nonzero(x[0]) == 0
    torch.testing.assert_close(x[1], torch.linalg.solve(a, b[1]))


def _with_agent_row(actor: StackedActor, agent: int, flat: torch.Tensor) -> dict[str, torch.Tensor]:
    """Parameters of ``actor`` with agent ``agent``'s rows taken from ``flat`` (differentiably)."""
    params, offset = {}, 0
    for name, parameter in actor.named_parameters():
        size = parameter[agent].numel()
        row = flat[offset : offset + size].view_as(parameter[agent]).unsqueeze(0)
        params[name] = torch.cat((parameter[:agent].detach(), row, parameter[agent + 1 :].detach()))
        offset += size
    return params


@pytest.mark.parametrize("form", ["all_agents", "alone", "gauss_newton"])
@pytest.mark.parametrize("head", sorted(HEADS))
def test_fisher_vector_product_equals_explicit_kl_hessian(head: str, form: str) -> None:
    torch.manual_seed(0)
    agent, damping = 1, 0.1
    actor = StackedActor(2, 3, 2, head=head, hidden_sizes=(4,), output_gain=1.0).to(DTYPE)
    obs = torch.randn(32, 2, 3, dtype=DTYPE)
    old = actor(obs).detach()

    def mean_kl(flat: torch.Tensor) -> torch.Tensor:
        new = functional_call(actor, _with_agent_row(actor, agent, flat), (obs,))
        return actor.head.kl(old, new)[:, agent].mean()

    theta = actor.flat_agent_params([agent])
    hessian = torch.autograd.functional.hessian(mean_kl, theta[0])
    agent_obs, agent_old = obs[:, agent].unsqueeze(0), old[:, agent].unsqueeze(0)
    if form == "all_agents":
        kl = actor.kl(obs, old)[:, agent].mean()
        fvp = fisher_vector_product(
            kl,
            list(actor.parameters()),
            damping,
            flatten=lambda grads: agent_rows(grads, agent).unsqueeze(0),
        )
    elif form == "alone":
        leaf = theta.clone().requires_grad_()
        policy = AgentLinearisation(actor, agent_obs, leaf)
        fvp = fisher_vector_product(
            actor.head.kl(agent_old, policy.params).mean(), [leaf], damping, flatten=lambda g: g[0]
        )
    else:
        policy = AgentLinearisation(actor, agent_obs, theta)
        fvp = gauss_newton_fvp(policy.jvp, policy.vjp, actor.head.fisher(agent_old), damping)
    vector = torch.randn(1, actor.n_agent_params, dtype=DTYPE)
    expected = vector @ hessian.T + damping * vector
    assert torch.linalg.norm(vector @ hessian.T) > 1e-2 * torch.linalg.norm(vector)
    torch.testing.assert_close(fvp(vector), expected, rtol=1e-6, atol=1e-9)
    torch.testing.assert_close(fvp(2.0 * vector), 2.0 * expected, rtol=1e-6, atol=1e-9)


def test_natural_step_fills_the_quadratic_trust_region() -> None:
    fisher = _spd(12, 0.5, 5.0, seed=2)
    gradient = torch.randn(12, generator=torch.Generator().manual_seed(3), dtype=DTYPE)
    max_kl = 1e-3
    step = natural_step(gradient[None], lambda v: v @ fisher.T, max_kl, cg_iterations=12)[0]
    assert abs(0.5 * step @ fisher @ step - max_kl) < 1e-6 * max_kl
    direction = torch.linalg.solve(fisher, gradient)
    cosine = step @ direction / (torch.linalg.norm(step) * torch.linalg.norm(direction))
    assert cosine > 1.0 - 1e-10


def test_natural_step_of_zero_gradient_is_zero() -> None:
    fisher = _spd(4, 1.0, 2.0, seed=2)
    step = natural_step(torch.zeros(1, 4, dtype=DTYPE), lambda v: v @ fisher.T, 1e-3)
    assert torch.count_nonzero(step) == 0


Evaluate = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


def _quadratic_problem(
    kl_scale: float, surrogate_scale: float
) -> tuple[Evaluate, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Linear surrogate ``surrogate_scale g.dx`` and KL ``kl_scale dx^T F dx / 2`` around ``x0``
    (one run: rows ``[1, 6]``)."""
    fisher = _spd(6, 0.5, 3.0, seed=4)
    generator = torch.Generator().manual_seed(5)
    x0 = torch.randn(1, 6, generator=generator, dtype=DTYPE)
    gradient = torch.randn(1, 6, generator=generator, dtype=DTYPE)

    def evaluate(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        dx = x - x0
        return surrogate_scale * (gradient * dx).sum(-1), 0.5 * kl_scale * (dx @ fisher * dx).sum(
            -1
        )

    step = natural_step(gradient, lambda v: v @ fisher.T, 1e-3, cg_iterations=6)
    return evaluate, x0, step, (gradient * step).sum(-1)


def test_line_search_backtracks_into_the_trust_region() -> None:
    max_kl = 1e-3
    evaluate, x0, step, expected = _quadratic_problem(kl_scale=3.0, surrogate_scale=1.0)
    result = backtracking_line_search(evaluate, x0, step, expected, max_kl)
    assert result.accepted.tolist() == [True]
    assert result.step_fraction.tolist() == [0.5]
    assert float(result.kl) <= max_kl
    assert abs(float(result.kl) - 0.75 * max_kl) < 1e-6 * max_kl
    assert abs(float(result.improvement) - 0.5 * float(expected)) < 1e-9
    torch.testing.assert_close(result.params, x0 + 0.5 * step, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("kl_scale", "surrogate_scale"),
    [(1e6, 1.0), (1.0, 0.3), (1.0, -1.0)],
    ids=["kl_too_large", "improvement_below_ratio", "surrogate_decreases"],
)
def test_rejected_line_search_returns_the_old_parameters(
    kl_scale: float, surrogate_scale: float
) -> None:
    evaluate, x0, step, expected = _quadratic_problem(kl_scale, surrogate_scale)
    result = backtracking_line_search(evaluate, x0, step, expected, 1e-3)
    assert result.accepted.tolist() == [False]
    assert torch.equal(result.params, x0)
    assert [float(result.step_fraction), float(result.improvement), float(result.kl)] == [0.0] * 3


def test_line_search_accepts_each_run_on_its_own() -> None:
    """Two runs in one search: one accepts the half step, the other rejects every fraction."""
    evaluate_a, x0_a, step_a, expected_a = _quadratic_problem(kl_scale=3.0, surrogate_scale=1.0)
    evaluate_b, x0_b, step_b, expected_b = _quadratic_problem(kl_scale=1e6, surrogate_scale=1.0)

    def evaluate(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        (sa, ka), (sb, kb) = evaluate_a(x[:1]), evaluate_b(x[1:])
        return torch.cat((sa, sb)), torch.cat((ka, kb))

    result = backtracking_line_search(
        evaluate,
        torch.cat((x0_a, x0_b)),
        torch.cat((step_a, step_b)),
        torch.cat((expected_a, expected_b)),
        1e-3,
    )
    assert result.accepted.tolist() == [True, False]
    assert result.step_fraction.tolist() == [0.5, 0.0]
    assert result.accepted_at.tolist() == [1, -1]  # the second candidate, decay^1
    assert result.tried == 10
    torch.testing.assert_close(result.params[0], x0_a[0] + 0.5 * step_a[0], rtol=0, atol=1e-12)
    assert torch.equal(result.params[1], x0_b[0])


def test_rejected_line_search_restores_an_actor_bit_exactly() -> None:
    torch.manual_seed(6)
    actor = StackedActor(3, 5, 4)
    snapshot = [parameter.detach().clone() for parameter in actor.parameters()]
    agent, obs = 2, torch.randn(16, 3, 5)
    old_params = actor(obs).detach()
    calls = []

    @torch.no_grad()
    def evaluate(flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        calls.append(flat)
        actor.set_flat_agent_params([agent], flat)
        return -actor.kl(obs, old_params)[:, agent].mean().reshape(1), torch.zeros(1)

    old_flat = actor.flat_agent_params([agent])
    step = 1e-3 * torch.randn(1, actor.n_agent_params)
    result = backtracking_line_search(evaluate, old_flat, step, torch.ones(1), 1e-2, steps=10)
    actor.set_flat_agent_params([agent], result.params)
    assert result.accepted.tolist() == [False]
    assert len(calls) == 11
    for parameter, saved in zip(actor.parameters(), snapshot, strict=True):
        assert torch.equal(parameter, saved)
