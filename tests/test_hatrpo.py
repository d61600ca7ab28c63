"""HATRPO(-UCB) learner (``uavcb.algos.hatrpo``) and its critic pieces (``uavcb.algos.common``).

Every fact is checked against an independent computation: a deep copy of the networks taken
before the update gives the old policy, the old critic and the old value statistics, from which
KLs, probability ratios, compound ratios, advantages and surrogates are recomputed here.
"""

from __future__ import annotations

import copy
import math

import pytest
import torch

from uavcb.algos.base import EnvSpec, Rollout, collect_rollout
from uavcb.algos.common import ValueNormalizer, clip_grad_norm_per_agent, clipped_value_loss
from uavcb.algos.hatrpo import HATRPO, HATRPOConfig
from uavcb.env.core import ACTION_DIM, UVAAEnv
from uavcb.policies.actor import StackedActor
from uavcb.policies.critic import StackedCritic
from uavcb.runs import build_config, build_learner, evaluate_on_tasks, make_env
from uavcb.scenario import Scenario

DTYPE = torch.float64
NUM_UAVS = 4
TASKS = 128
KL_TOLERANCE = 1e-3
"""Relative slack on ``max_kl``: the line search accepts on the same mean KL (same formula, same
float64 batch), so only summation-order rounding separates the two numbers."""


def _learner(
    policy: str = "beta", seed: int = 0, num_uavs: int = NUM_UAVS, **options: object
) -> tuple[UVAAEnv, HATRPO]:
    """A float64 env of ``TASKS`` tasks and a small HATRPO learner for it."""
    env = UVAAEnv(Scenario(num_uavs=num_uavs), num_envs=TASKS, seed=seed, dtype=DTYPE)
    spec = EnvSpec(
        num_agents=env.num_agents,
        obs_dim=env.observation_dim,
        state_dim=env.state_dim,
        action_dim=ACTION_DIM,
    )
    config = HATRPOConfig(policy=policy, hidden_sizes=(16, 16), **options)
    return env, HATRPO(spec, config, seed=seed, dtype=DTYPE)


def _rollout(env: UVAAEnv, learner: HATRPO) -> Rollout:
    """One batch of one-slot episodes under the learner's stochastic policy."""
    return collect_rollout(env, learner)[0]


def _agent_log_prob(actor: StackedActor, rollout: Rollout) -> torch.Tensor:
    """``[B, N]`` log-probabilities of the rollout actions under ``actor``."""
    with torch.no_grad():
        return actor.log_prob(rollout.obs, rollout.actions)


def _agent_kl(old: StackedActor, new: StackedActor, rollout: Rollout) -> torch.Tensor:
    """``[N]`` mean ``KL(old || new)`` of each agent over the rollout observations."""
    with torch.no_grad():
        return new.head.kl(old(rollout.obs), new(rollout.obs)).mean(dim=0)


def _reference_advantages(learner: HATRPO, rollout: Rollout) -> torch.Tensor:
    """``[B, N]`` advantages the update should use, from copies of the critic and statistics."""
    critic = copy.deepcopy(learner.critic)
    normalizer = copy.deepcopy(learner.value_normalizer)
    with torch.no_grad():
        baseline = critic(rollout.state) * normalizer.std + normalizer.mean
        advantages = rollout.reward - baseline
        return (advantages - advantages.mean(0)) / (advantages.std(0) + 1e-8)


def _params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


# ----------------------------------------------------------------------------- trust region
@pytest.mark.parametrize(
    ("fvp", "options"),
    [("gauss_newton", {}), ("autograd", {}), ("gauss_newton", {"max_kl": 0.5, "fvp_damping": 0.0})],
    ids=["gauss_newton", "autograd", "large_step_backtracks"],
)
@pytest.mark.parametrize("policy", ["beta", "gaussian"])
def test_each_agent_stays_in_trust_region_or_is_restored(
    policy: str, fvp: str, options: dict
) -> None:
    env, learner = _learner(policy, fvp=fvp, **options)
    max_kl = learner.config.max_kl
    for _ in range(3):
        rollout = _rollout(env, learner)
        old = copy.deepcopy(learner.actor)
        stats = learner.update(rollout)
        kl = _agent_kl(old, learner.actor, rollout)
        for agent in range(NUM_UAVS):
            restored = torch.equal(
                old.flat_agent_params([agent]), learner.actor.flat_agent_params([agent])
            )
            assert restored or float(kl[agent]) <= max_kl * (1 + KL_TOLERANCE), (agent, kl)
            if restored:
                assert float(kl[agent]) == 0.0
        # The learner reports the same KLs (rejected agents count as 0).
        assert stats["actor_kl"] == pytest.approx(float(kl.mean()), rel=1e-9, abs=1e-15)
        assert stats["actor_kl_max"] == pytest.approx(float(kl.max()), rel=1e-9, abs=1e-15)
        assert 0.0 <= stats["actor_step_fraction"] <= 1.0
    if options:  # the full step of this configuration leaves the trust region
        assert stats["actor_step_fraction"] < 1.0


@pytest.mark.parametrize("policy", ["beta", "gaussian"])
def test_rejected_steps_restore_parameters_bit_for_bit(policy: str) -> None:
    env, learner = _learner(policy, accept_ratio=1e9)  # no step can improve that much
    rollout = _rollout(env, learner)
    before = _params(learner.actor)
    stats = learner.update(rollout)
    for old, new in zip(before, learner.actor.parameters(), strict=True):
        assert torch.equal(old, new)
    assert stats["actor_accept_rate"] == 0.0
    assert stats["actor_kl"] == stats["actor_surrogate_gain"] == 0.0
    for ratio in learner.last_compound_ratios:
        assert torch.equal(ratio, torch.ones_like(ratio))


@pytest.mark.parametrize("policy", ["beta", "gaussian"])
def test_surrogate_of_each_agent_does_not_decrease(policy: str) -> None:
    env, learner = _learner(policy)
    for _ in range(2):
        rollout = _rollout(env, learner)
        old = copy.deepcopy(learner.actor)
        advantages = _reference_advantages(learner, rollout)
        stats = learner.update(rollout)
        old_lp, new_lp = _agent_log_prob(old, rollout), _agent_log_prob(learner.actor, rollout)
        ratio = torch.exp(new_lp - old_lp)  # [B, N]
        compound = torch.ones(TASKS, dtype=DTYPE)
        gains = []
        for agent in learner.last_permutation[0].tolist():
            weighted = compound * advantages[:, agent]
            # L(new) - L(old), Eq. 19 (the old policy's ratio is 1).
            gains.append(float((weighted * ratio[:, agent]).mean() - weighted.mean()))
            compound = compound * ratio[:, agent]
        assert min(gains) >= 0.0, gains
        assert stats["actor_surrogate_gain"] >= 0.0
        assert stats["actor_surrogate_gain"] == pytest.approx(sum(gains) / NUM_UAVS, rel=1e-6)


@pytest.mark.parametrize("policy", ["beta", "gaussian"])
def test_compound_ratio_is_product_of_earlier_agents_ratios(policy: str) -> None:
    env, learner = _learner(policy)
    for _ in range(2):
        rollout = _rollout(env, learner)
        old = copy.deepcopy(learner.actor)
        learner.update(rollout)
        ratio = torch.exp(_agent_log_prob(learner.actor, rollout) - _agent_log_prob(old, rollout))
        permutation = learner.last_permutation[0].tolist()
        assert len(learner.last_compound_ratios) == NUM_UAVS
        first = learner.last_compound_ratios[0][0]
        assert learner.last_compound_ratios[0].shape == (1, TASKS)
        assert torch.equal(first, torch.ones_like(first))
        for k in range(1, NUM_UAVS):
            expected = ratio[:, permutation[:k]].prod(dim=1)
            torch.testing.assert_close(
                learner.last_compound_ratios[k][0], expected, rtol=1e-5, atol=0.0
            )
            assert not torch.equal(expected, torch.ones_like(expected))


def test_permutation_is_random_permutation_of_agents() -> None:
    env, learner = _learner()
    rollout = _rollout(env, learner)
    orders = []
    for _ in range(5):
        learner.update(rollout)
        order = learner.last_permutation[0].tolist()
        assert sorted(order) == list(range(NUM_UAVS))
        orders.append(tuple(order))
    assert len(set(orders)) >= 2, orders


@pytest.mark.parametrize("policy", ["beta", "gaussian"])
def test_gauss_newton_and_autograd_fvp_give_the_same_update(policy: str) -> None:
    env, gauss_newton = _learner(policy, fvp="gauss_newton")
    _, autograd = _learner(policy, fvp="autograd")
    rollout = _rollout(env, gauss_newton)
    autograd.generators[0].set_state(gauss_newton.generators[0].get_state())
    for _ in range(2):
        stats_gn, stats_ad = gauss_newton.update(rollout), autograd.update(rollout)
        assert stats_gn["actor_step_fraction"] == stats_ad["actor_step_fraction"]
        for a, b in zip(gauss_newton.actor.parameters(), autograd.actor.parameters(), strict=True):
            # Same Hessian at the old policy: observed differences ~1e-15 in float64.
            torch.testing.assert_close(a, b, rtol=0.0, atol=1e-8)


# ----------------------------------------------------------------------------- critic
def test_critic_fits_a_fixed_rollout() -> None:
    env, learner = _learner()
    rollout = _rollout(env, learner)

    def value_error() -> float:
        # Merging the same batch again leaves mean and std unchanged, so targets are fixed.
        normalizer = copy.deepcopy(learner.value_normalizer)
        normalizer.update(rollout.reward)
        with torch.no_grad():
            targets = normalizer.normalize(rollout.reward)
            return float((learner.critic(rollout.state) - targets).square().mean())

    losses = []
    learner.update(rollout)
    errors = [value_error()]
    for _ in range(10):
        losses.append(learner.update(rollout)["value_loss"])
        errors.append(value_error())
    assert errors[-1] < 0.5 * errors[0], errors
    assert losses[-1] < losses[0], losses


def test_clip_grad_norm_per_agent_clips_only_large_gradients() -> None:
    generator = torch.Generator().manual_seed(0)
    critic = StackedCritic(3, 5, (8, 8), generator=generator).to(DTYPE)
    scale = torch.tensor([100.0, 1e-3, 30.0], dtype=DTYPE)  # agents 0 and 2 exceed max_norm
    for parameter in critic.parameters():
        noise = torch.randn(parameter.shape, generator=generator, dtype=DTYPE)
        parameter.grad = noise * scale.view(-1, *([1] * (parameter.dim() - 1)))
    before = [p.grad.clone() for p in critic.parameters()]

    def norms(grads: list[torch.Tensor]) -> torch.Tensor:
        return torch.stack([torch.cat([g[i].reshape(-1) for g in grads]).norm() for i in range(3)])

    max_norm = 1.0
    norms_before = norms(before)
    assert norms_before[0] > max_norm and norms_before[2] > max_norm > norms_before[1]
    returned = clip_grad_norm_per_agent(critic, max_norm)
    torch.testing.assert_close(returned, norms_before, rtol=1e-12, atol=0.0)
    after = [p.grad for p in critic.parameters()]
    norms_after = norms(after)
    for agent in (0, 2):
        assert norms_after[agent] <= max_norm + 1e-6
        assert norms_after[agent] == pytest.approx(max_norm, rel=1e-5)
        for old, new in zip(before, after, strict=True):  # direction kept
            torch.testing.assert_close(
                new[agent] * norms_before[agent] / norms_after[agent],
                old[agent],
                rtol=1e-10,
                atol=1e-12,
            )
    for old, new in zip(before, after, strict=True):
        assert torch.equal(old[1], new[1])


def test_value_normalizer_merges_batches_exactly() -> None:
    generator = torch.Generator().manual_seed(3)
    batches = [
        torch.randn(size, 3, generator=generator, dtype=DTYPE) * 40.0 + 70.0
        for size in (1, 17, 64, 5)
    ]
    normalizer = ValueNormalizer(3)
    for batch in batches:
        normalizer.update(batch)
    data = torch.cat(batches)
    torch.testing.assert_close(normalizer.mean, data.mean(0), rtol=1e-10, atol=0.0)
    torch.testing.assert_close(normalizer.std, data.std(0, correction=0), rtol=1e-10, atol=0.0)
    assert float(normalizer.count) == data.shape[0]
    torch.testing.assert_close(
        normalizer.denormalize(normalizer.normalize(data)), data, rtol=1e-12, atol=1e-12
    )
    normalized = normalizer.normalize(data)
    torch.testing.assert_close(normalized.mean(0), torch.zeros(3, dtype=DTYPE), rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    ("huber_delta", "expected"),
    # Per element: max(l(t - v), l(t - v_old - clip(v - v_old, -0.2, 0.2))), by hand:
    #   v = 1.0, v_old = 0.5, t = 2.0: clipped 0.7, errors 1.0 / 1.3
    #   v = 0.5, v_old = 0.5, t = 0.0: clipped 0.5, errors -0.5 / -0.5
    #   v = -0.3, v_old = 0.0, t = 0.0: clipped -0.2, errors 0.3 / 0.2
    [
        (None, [0.5 * 1.3**2, 0.5 * 0.5**2, 0.5 * 0.3**2]),  # 0.845, 0.125, 0.045
        (1.0, [1.3 - 0.5, 0.5 * 0.5**2, 0.5 * 0.3**2]),
    ],  # Huber: 1.3 is beyond the width
    ids=["squared", "huber"],
)
def test_clipped_value_loss_by_hand(huber_delta: float | None, expected: list[float]) -> None:
    values = torch.tensor([1.0, 0.5, -0.3], dtype=DTYPE)
    old_values = torch.tensor([0.5, 0.5, 0.0], dtype=DTYPE)
    targets = torch.tensor([2.0, 0.0, 0.0], dtype=DTYPE)
    expected_t = torch.tensor(expected, dtype=DTYPE)
    # Three tasks of one agent: the batch mean.
    batch = clipped_value_loss(
        values[:, None], old_values[:, None], targets[:, None], 0.2, huber_delta
    )
    assert batch.shape == (1,)
    assert float(batch[0]) == pytest.approx(sum(expected) / 3, rel=1e-12)
    # One task of three agents: one loss per agent, never mixed.
    per_agent = clipped_value_loss(values[None], old_values[None], targets[None], 0.2, huber_delta)
    torch.testing.assert_close(per_agent, expected_t, rtol=1e-12, atol=0.0)


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("policy", "categorical"),
        ("max_kl", 0.0),
        ("max_kl", -0.01),
        ("critic_optimizer", "adamw"),
        ("fvp", "exact"),
        ("cg_iterations", 0),
        ("backtrack_decay", 1.0),
    ],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        HATRPOConfig(**{field: value})


# ----------------------------------------------------------------------------- learning
def _learning_curve(
    overrides: list[str], epochs: int
) -> tuple[dict[str, float], float, dict[str, float]]:
    """Initial deterministic eval metrics, initial stochastic train reward, final eval metrics."""
    config = build_config("hatrpo-ucb", None, overrides)
    env = make_env(config, config.tasks_per_epoch, seed=config.seed)
    eval_env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    tasks = eval_env.sample_tasks()
    learner = build_learner(config, env)
    initial = evaluate_on_tasks(learner, eval_env, tasks)
    stochastic = math.nan
    for epoch in range(epochs):
        rollout, _ = collect_rollout(env, learner)
        if epoch == 0:
            stochastic = float(rollout.reward.mean())
        learner.update(rollout)
    return initial, stochastic, evaluate_on_tasks(learner, eval_env, tasks)


def test_hatrpo_ucb_learns_small_scenario() -> None:
    # Measured (seeds 0-2): initial eval reward ~40-49 (every UAV near the box centre: d_min
    # penalties), initial stochastic reward ~72, final eval reward ~90 after 40 epochs; violated
    # pairs 6 -> ~0.15.
    initial, stochastic, final = _learning_curve(
        [
            "scenario.num_uavs=4",
            "tasks_per_epoch=128",
            "eval_tasks=256",
            "learner.hidden_sizes=[32,32]",
            "seed=0",
        ],
        epochs=40,
    )
    assert final["eval/reward"] - initial["eval/reward"] > 30.0, (initial, final)
    assert final["eval/reward"] - stochastic > 10.0, (stochastic, final)
    assert final["eval/violations"] < 0.2 * initial["eval/violations"], (initial, final)


@pytest.mark.slow
def test_hatrpo_ucb_learns_paper_scenario() -> None:
    # Measured (seed 0, 300 epochs of 200 tasks, ~70 s): eval reward -127 -> ~90, violated
    # pairs 120 -> ~1, rate 2.7e6 -> 6.3e6 bit/s; initial stochastic reward ~69.
    initial, stochastic, final = _learning_curve(
        ["tasks_per_epoch=200", "eval_tasks=256", "seed=0"], epochs=300
    )
    assert final["eval/reward"] - initial["eval/reward"] > 150.0, (initial, final)
    assert final["eval/reward"] - stochastic > 12.0, (stochastic, final)
    assert final["eval/violations"] < 0.1 * initial["eval/violations"], (initial, final)
    assert final["eval/rate_bps"] > 1.8 * initial["eval/rate_bps"], (initial, final)
