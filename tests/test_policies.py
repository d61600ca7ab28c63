"""Stacked networks, distribution heads and samplers of ``uavcb.policies``."""

from __future__ import annotations

import math

import pytest
import torch
from scipy import stats
from torch import nn
from torch.distributions import Beta, Normal, kl_divergence

from uavcb.policies import (
    HEADS,
    AgentLinearisation,
    StackedActor,
    StackedCritic,
    StackedMLP,
    agent_rows,
    make_head,
    sample_gamma,
)

DTYPE = torch.float64


def _copy_into_stacked(modules: list[nn.Sequential], stacked: StackedMLP) -> None:
    """Load the ``Linear`` layers of ``modules[i]`` into agent ``i`` of ``stacked``."""
    with torch.no_grad():
        for agent, module in enumerate(modules):
            linears = [layer for layer in module if isinstance(layer, nn.Linear)]
            for linear, layer in zip(linears, stacked.layers, strict=True):
                layer.weight[agent].copy_(linear.weight.T)
                layer.bias[agent].copy_(linear.bias)


def _sequential(sizes: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(n_in, n_out), nn.ReLU()]
    return nn.Sequential(*layers[:-1]).to(DTYPE)


def test_stacked_mlp_equals_separate_sequentials() -> None:
    torch.manual_seed(0)
    sizes = (5, 7, 6, 4)
    modules = [_sequential(sizes) for _ in range(3)]
    stacked = StackedMLP(3, 5, (7, 6), 4).to(DTYPE)
    _copy_into_stacked(modules, stacked)
    x = torch.randn(8, 3, 5, dtype=DTYPE)
    out = stacked(x)
    assert out.shape == (8, 3, 4)
    for agent, module in enumerate(modules):
        torch.testing.assert_close(out[:, agent], module(x[:, agent]), rtol=0, atol=1e-6)


def test_shared_mlp_applies_one_network_to_every_agent() -> None:
    torch.manual_seed(1)
    module = _sequential((5, 7, 4))
    shared = StackedMLP(1, 5, (7,), 4).to(DTYPE)
    _copy_into_stacked([module], shared)
    x = torch.randn(8, 6, 5, dtype=DTYPE)
    torch.testing.assert_close(shared(x), module(x), rtol=0, atol=1e-6)


def test_stacked_mlp_rejects_a_wrong_agent_count() -> None:
    with pytest.raises(ValueError, match="x.shape"):
        StackedMLP(3, 5)(torch.zeros(2, 4, 5))


def test_orthogonal_init_per_agent_with_layer_gains() -> None:
    torch.manual_seed(2)
    mlp = StackedMLP(3, 5, (64, 64), 4, output_gain=0.01).to(DTYPE)
    gains = [math.sqrt(2.0), math.sqrt(2.0), 0.01]
    for layer, gain in zip(mlp.layers, gains, strict=True):
        n_in, n_out = layer.weight.shape[1:]
        for w in layer.weight:
            gram = w @ w.T if n_in <= n_out else w.T @ w
            eye = torch.eye(min(n_in, n_out), dtype=DTYPE)
            torch.testing.assert_close(gram, gain**2 * eye, rtol=0, atol=1e-6 * gain**2)
        assert not torch.allclose(layer.weight[0], layer.weight[1])
        assert torch.count_nonzero(layer.bias) == 0


def test_seeded_init_is_reproducible() -> None:
    nets = [StackedActor(3, 5, 4, generator=torch.Generator().manual_seed(7)) for _ in range(2)]
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(a, b)


def test_flat_agent_params_write_one_agent_only() -> None:
    torch.manual_seed(3)
    actor = StackedActor(3, 5, 4, head="gaussian").to(DTYPE)
    before = actor.flat_agent_params([0, 1, 2])
    assert before.shape == (3, actor.n_agent_params)
    assert torch.equal(actor.flat_agent_params([2, 0]), before[[2, 0]])
    new = torch.randn(1, actor.n_agent_params, dtype=DTYPE)
    actor.set_flat_agent_params([1], new)
    assert torch.equal(actor.flat_agent_params([1]), new)
    assert torch.equal(actor.flat_agent_params([0]), before[:1])
    assert torch.equal(actor.flat_agent_params([2]), before[2:])
    with pytest.raises(ValueError, match="flat.shape"):
        actor.set_flat_agent_params([0], new[:, :-1])


HEAD_CASES = [(name, {}) for name in sorted(HEADS)] + [("beta", {"init_concentration": 40.0})]


@pytest.mark.parametrize(("name", "options"), HEAD_CASES)
def test_agent_linearisation_is_the_agents_policy_and_its_jacobian(name: str, options) -> None:
    torch.manual_seed(4)
    actor = StackedActor(
        3, 5, 4, head=name, hidden_sizes=(6, 7), output_gain=1.0, head_options=options
    ).to(DTYPE)
    obs = torch.randn(16, 3, 5, dtype=DTYPE)
    agent = 1
    theta = actor.flat_agent_params([agent])
    policy = AgentLinearisation(actor, obs[:, agent].unsqueeze(0), theta)
    torch.testing.assert_close(policy.params[0], actor(obs)[:, agent], rtol=0, atol=1e-12)

    def params_of(flat: torch.Tensor) -> torch.Tensor:
        return AgentLinearisation(actor, obs[:, agent].unsqueeze(0), flat).params

    jacobian = torch.autograd.functional.jacobian(params_of, theta).reshape(-1, theta.numel())
    vector = torch.randn(1, theta.numel(), dtype=DTYPE)
    cotangent = torch.randn_like(policy.params)
    torch.testing.assert_close(policy.jvp(vector).reshape(-1), jacobian @ vector[0])
    torch.testing.assert_close(policy.vjp(cotangent)[0], jacobian.T @ cotangent.reshape(-1))
    # two agents at once (rows of two runs) give each agent's own linearisation
    both = AgentLinearisation(
        actor, obs[:, [2, 0]].transpose(0, 1), actor.flat_agent_params([2, 0])
    )
    torch.testing.assert_close(both.params, actor(obs)[:, [2, 0]].transpose(0, 1))
    # the other agents' rows do not move the agent's policy
    grads = torch.autograd.grad(actor(obs)[:, agent].square().sum(), list(actor.parameters()))
    for other in (0, 2):
        assert torch.count_nonzero(agent_rows(grads, other)) == 0


def _beta_params(n: int, act_dim: int) -> torch.Tensor:
    return 1.0 + 4.0 * torch.rand(n, act_dim, 2, dtype=DTYPE)


def _gaussian_params(n: int, act_dim: int) -> torch.Tensor:
    mean = torch.rand(n, act_dim, dtype=DTYPE)
    std = 0.05 + 0.5 * torch.rand(n, act_dim, dtype=DTYPE)
    return torch.stack((mean, std), dim=-1)


def _torch_beta(params: torch.Tensor) -> Beta:
    return Beta(params[..., 0], params[..., 1])


def _torch_normal(params: torch.Tensor) -> Normal:
    return Normal(params[..., 0], params[..., 1])


REFERENCES = {"beta": (_beta_params, _torch_beta), "gaussian": (_gaussian_params, _torch_normal)}


@pytest.mark.parametrize("name", sorted(HEADS))
def test_head_log_prob_entropy_kl_match_torch_distributions(name: str) -> None:
    torch.manual_seed(5)
    make_params, reference = REFERENCES[name]
    head = make_head(name, 1, 3)
    old, new = make_params(10, 3), make_params(10, 3)
    actions = reference(old).sample()
    torch.testing.assert_close(
        head.log_prob(old, actions), reference(old).log_prob(actions).sum(-1), rtol=1e-10, atol=0
    )
    torch.testing.assert_close(
        head.entropy(old), reference(old).entropy().sum(-1), rtol=1e-10, atol=0
    )
    torch.testing.assert_close(
        head.kl(old, new), kl_divergence(reference(old), reference(new)).sum(-1), rtol=1e-10, atol=0
    )


@pytest.mark.parametrize("name", sorted(HEADS))
def test_head_kl_matches_monte_carlo(name: str) -> None:
    """``E_old[log p_old - log p_new]`` over 4e5 of the head's own samples: 3 sigma < 2 %."""
    make_params = REFERENCES[name][0]
    head = make_head(name, 1, 2)
    torch.manual_seed(6)
    old, new = make_params(1, 2), make_params(1, 2)
    n = 400_000
    actions = head.sample(old.expand(n, 2, 2), torch.Generator().manual_seed(0))
    log_ratio = head.log_prob(old, actions) - head.log_prob(new, actions)
    estimate, sigma = log_ratio.mean(), log_ratio.std() / math.sqrt(n)
    exact = head.kl(old, new)[0]
    assert sigma < 0.0067 * exact
    assert abs(estimate - exact) < 3.0 * sigma


@pytest.mark.parametrize("concentration", [0.3, 1.0, 1.0 + math.log(2.0), 20.0])
def test_gamma_sampler_matches_the_gamma_distribution(concentration: float) -> None:
    shape = torch.full((20_000,), concentration, dtype=DTYPE)
    samples = sample_gamma(shape, torch.Generator().manual_seed(1))
    result = stats.kstest(samples.numpy(), stats.gamma(concentration).cdf)
    assert result.pvalue > 1e-3


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_gamma_sampler_rejects_invalid_concentration(bad: float) -> None:
    with pytest.raises(ValueError, match="concentration"):
        sample_gamma(torch.tensor([1.0, bad]))


@pytest.mark.parametrize("name", sorted(HEADS))
def test_seeded_sampling_is_reproducible(name: str) -> None:
    torch.manual_seed(7)
    actor = StackedActor(3, 5, 4, head=name)
    obs = torch.randn(32, 3, 5)
    first = actor.sample(obs, torch.Generator().manual_seed(11))
    again = actor.sample(obs, torch.Generator().manual_seed(11))
    other = actor.sample(obs, torch.Generator().manual_seed(12))
    assert first[0].shape == (32, 3, 4) and first[1].shape == (32, 3)
    assert torch.equal(first[0], again[0]) and torch.equal(first[1], again[1])
    assert not torch.equal(first[0], other[0])
    assert first[1].requires_grad is False
    torch.testing.assert_close(first[1], actor.log_prob(obs, first[0]).detach())


@pytest.mark.parametrize("name", sorted(HEADS))
def test_deterministic_action_is_the_mean_of_samples(name: str) -> None:
    torch.manual_seed(8)
    actor = StackedActor(2, 5, 4, head=name, output_gain=1.0).to(DTYPE)
    obs = torch.randn(1, 2, 5, dtype=DTYPE)
    n = 100_000
    actions, _ = actor.sample(obs.expand(n, 2, 5), torch.Generator().manual_seed(0))
    mean = actor.deterministic(obs)[0].detach()
    sigma = actions.std(0) / math.sqrt(n)
    assert bool(((actions.mean(0) - mean).abs() < 4.0 * sigma).all())
    if name == "beta":
        assert bool(((mean > 0) & (mean < 1)).all())
        assert bool(((actions > 0) & (actions < 1)).all())


def test_initial_policies_are_near_the_box_centre() -> None:
    torch.manual_seed(9)
    obs = torch.randn(64, 3, 5)
    beta = StackedActor(3, 5, 4, head="beta")(obs)
    torch.testing.assert_close(beta, torch.full_like(beta, 1.0 + math.log(2.0)), rtol=0, atol=0.05)
    gaussian = StackedActor(3, 5, 4, head="gaussian", head_options={"init_std": 0.3})(obs)
    torch.testing.assert_close(gaussian[..., 0], torch.full((64, 3, 4), 0.5), rtol=0, atol=0.1)
    torch.testing.assert_close(gaussian[..., 1], torch.full((64, 3, 4), 0.3), rtol=1e-6, atol=0)


@pytest.mark.parametrize("concentration", [3.0, 40.0, 200.0])
def test_beta_initial_concentration_sets_the_initial_spread_around_half(concentration) -> None:
    torch.manual_seed(9)
    params = StackedActor(3, 5, 4, head="beta", head_options={"init_concentration": concentration})(
        torch.randn(64, 3, 5)
    )
    total = params.sum(dim=-1)
    torch.testing.assert_close(total, torch.full_like(total, concentration), rtol=0.01, atol=0)
    mean = params[..., 0] / total
    torch.testing.assert_close(mean, torch.full_like(mean, 0.5), rtol=0, atol=0.01)


@pytest.mark.parametrize("concentration", [2.0, 1.0, -5.0])
def test_beta_initial_concentration_must_exceed_two(concentration) -> None:
    with pytest.raises(ValueError, match="init_concentration"):
        StackedActor(3, 5, 4, head="beta", head_options={"init_concentration": concentration})


def test_unknown_head_is_an_error() -> None:
    with pytest.raises(ValueError, match="head='tanh'"):
        StackedActor(3, 5, 4, head="tanh")


def test_critic_values_per_agent() -> None:
    critic = StackedCritic(3, 9)
    assert critic(torch.randn(16, 3, 9)).shape == (16, 3)
    assert StackedCritic(1, 9)(torch.randn(16, 5, 9)).shape == (16, 5)
