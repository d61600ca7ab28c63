"""PPO learner (``uavcb.algos.ppo``): MAPPO (shared networks) and IPPO (per-agent networks).

Facts are checked against hand values or an independent computation from a deep copy of the
networks taken before the update.
"""

from __future__ import annotations

import copy
import math

import pytest
import torch

from uavcb.algos.base import EnvSpec, Rollout, collect_rollout
from uavcb.algos.ppo import PPO, PPOConfig, clipped_surrogate
from uavcb.env.core import ACTION_DIM, EnvConfig, UVAAEnv
from uavcb.registry import get_algorithm
from uavcb.runs import build_config, build_learner, evaluate_on_tasks, make_env
from uavcb.scenario import Scenario

DTYPE = torch.float64
NUM_UAVS = 3
TASKS = 64
PRESETS = {
    "mappo": {"parameter_sharing": True, "critic_input": "state"},
    "ippo": {"parameter_sharing": False, "critic_input": "observation"},
}


def _learner(
    algo: str = "mappo", seed: int = 0, device: torch.device | str = "cpu", **options: object
) -> tuple[UVAAEnv, PPO]:
    """A float64 env of ``TASKS`` tasks (EP state) and a small PPO learner of preset ``algo``."""
    env = UVAAEnv(
        Scenario(num_uavs=NUM_UAVS),
        num_envs=TASKS,
        seed=seed,
        dtype=DTYPE,
        device=device,
        config=EnvConfig(observation="enhanced", global_state="ep"),
    )
    spec = EnvSpec(
        num_agents=env.num_agents,
        obs_dim=env.observation_dim,
        state_dim=env.state_dim,
        action_dim=ACTION_DIM,
    )
    config = PPOConfig(hidden_sizes=(16, 16), **{**PRESETS[algo], **options})
    return env, PPO(spec, config, seed=seed, device=device, dtype=DTYPE)


def _rollout(env: UVAAEnv, learner: PPO) -> Rollout:
    """One batch of one-slot episodes under the learner's stochastic policy."""
    return collect_rollout(env, learner)[0]


def _rows(module: torch.nn.Module, agent: int) -> list[torch.Tensor]:
    """Row ``agent`` of every stacked parameter, detached copies."""
    return [p[agent].detach().clone() for p in module.parameters()]


# ----------------------------------------------------------------------------- surrogate
def test_clipped_surrogate_by_hand() -> None:
    ratio = torch.tensor([0.5, 1.0, 1.5, 0.5, 1.5], dtype=DTYPE, requires_grad=True)
    advantages = torch.tensor([1.0, -1.0, 1.0, -1.0, -1.0], dtype=DTYPE)
    # min(rho A, clip(rho, 0.8, 1.2) A), by hand:
    #   0.5,  1: min(0.5, 0.8) = 0.5     (below the clip, A > 0: unclipped, pessimistic)
    #   1.0, -1: min(-1, -1) = -1
    #   1.5,  1: min(1.5, 1.2) = 1.2     (gain capped)
    #   0.5, -1: min(-0.5, -0.8) = -0.8  (loss from a decrease capped)
    #   1.5, -1: min(-1.5, -1.2) = -1.5  (an increase of a bad action is never capped)
    surrogate = clipped_surrogate(ratio, advantages, 0.2)
    expected = torch.tensor([0.5, -1.0, 1.2, -0.8, -1.5], dtype=DTYPE)
    torch.testing.assert_close(surrogate, expected, rtol=0.0, atol=1e-15)
    surrogate.sum().backward()
    # Clipped terms carry no gradient; unclipped ones carry A.
    torch.testing.assert_close(
        ratio.grad, torch.tensor([1.0, -1.0, 0.0, 0.0, -1.0], dtype=DTYPE), rtol=0.0, atol=0.0
    )


# ----------------------------------------------------------------------------- architecture
def test_mappo_shares_one_actor_and_one_critic_with_agent_ids() -> None:
    env, learner = _learner("mappo")
    assert learner.actor.n_agents == learner.critic.n_agents == 1
    for module in (learner.actor, learner.critic):
        assert all(p.shape[0] == 1 for p in module.parameters())
    assert learner.actor.body.in_features == env.observation_dim + NUM_UAVS
    assert learner.critic.body.in_features == env.state_dim + NUM_UAVS
    rollout = _rollout(env, learner)
    ids = torch.eye(NUM_UAVS, dtype=DTYPE).expand(TASKS, -1, -1)
    actor_input = learner.actor_input(rollout.obs)
    assert torch.equal(actor_input[..., : env.observation_dim], rollout.obs)
    assert torch.equal(actor_input[..., env.observation_dim :], ids)
    critic_input = learner.critic_input(rollout)
    assert torch.equal(critic_input[..., : env.state_dim], rollout.state)
    assert torch.equal(critic_input[..., env.state_dim :], ids)


@pytest.mark.parametrize("trained", [False, True])
def test_mappo_agents_with_identical_observations_act_by_their_ids(trained: bool) -> None:
    env, learner = _learner("mappo")
    if trained:
        for _ in range(3):
            learner.update(_rollout(env, learner))
    obs = env.reset().obs[:, :1].expand(-1, NUM_UAVS, -1)  # every agent sees agent 0's view
    actions = learner.act(obs, env.reset().state, deterministic=True).actions
    for agent in range(1, NUM_UAVS):
        assert (actions[:, agent] - actions[:, 0]).abs().amin() > 0.0, agent


def test_ippo_has_independent_actors_and_local_critics() -> None:
    env, learner = _learner("ippo")
    assert learner.actor.n_agents == learner.critic.n_agents == NUM_UAVS
    assert learner.actor.body.in_features == env.observation_dim  # no agent id
    assert learner.critic.body.in_features == env.observation_dim  # local, not the state
    rollout = _rollout(env, learner)
    assert torch.equal(learner.critic_input(rollout), rollout.obs)
    # The critic never reads the global state: garbage there changes nothing.
    twin = copy.deepcopy(learner)
    learner.update(rollout)
    twin.update(rollout._replace(state=torch.full_like(rollout.state, 1e6)))
    for module in ("actor", "critic"):
        for p, q in zip(
            getattr(learner, module).parameters(), getattr(twin, module).parameters(), strict=True
        ):
            assert torch.equal(p, q)


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_one_agents_reward_moves_only_the_networks_it_trains(algo: str) -> None:
    env, learner = _learner(algo)
    rollout = _rollout(env, learner)
    twin = copy.deepcopy(learner)
    reward = rollout.reward.clone()
    reward[:, 0] = reward[:, 0] + torch.linspace(-50.0, 50.0, TASKS, dtype=DTYPE)
    learner.update(rollout)
    twin.update(rollout._replace(reward=reward))
    for module in ("actor", "critic"):
        a, b = getattr(learner, module), getattr(twin, module)
        assert any(not torch.equal(p, q) for p, q in zip(_rows(a, 0), _rows(b, 0), strict=True))
        if algo == "ippo":  # independent learners: the other agents' rows are untouched
            for agent in range(1, NUM_UAVS):
                for p, q in zip(_rows(a, agent), _rows(b, agent), strict=True):
                    torch.testing.assert_close(p, q, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_value_statistics_are_pooled_when_shared_and_per_agent_otherwise(algo: str) -> None:
    env, learner = _learner(algo)
    rollout = _rollout(env, learner)
    learner.update(rollout)
    normalizer = learner.value_normalizer
    if algo == "mappo":
        expected_mean = rollout.reward.mean().reshape(1)
        expected_std = rollout.reward.std(correction=0).reshape(1)
    else:
        expected_mean = rollout.reward.mean(0)
        expected_std = rollout.reward.std(0, correction=0)
    torch.testing.assert_close(normalizer.mean, expected_mean, rtol=1e-10, atol=0.0)
    torch.testing.assert_close(normalizer.std, expected_std, rtol=1e-10, atol=0.0)


# ----------------------------------------------------------------------------- update
@pytest.mark.parametrize("algo", ["mappo", "ippo"])
@pytest.mark.parametrize("policy", ["gaussian", "beta"])
def test_update_improves_surrogate_and_reports_kl_and_clip_fraction(algo: str, policy: str) -> None:
    env, learner = _learner(algo, policy=policy, ppo_epochs=10, minibatches=2, actor_lr=3e-3)
    rollout = _rollout(env, learner)
    old_actor, old_critic = copy.deepcopy(learner.actor), copy.deepcopy(learner.critic)
    normalizer = copy.deepcopy(learner.value_normalizer)
    stats = learner.update(rollout)
    assert {
        "policy_loss",
        "entropy",
        "approx_kl",
        "clip_fraction",
        "value_loss",
        "timers/actor_update_s",
        "timers/critic_update_s",
    } <= stats.keys()
    assert all(math.isfinite(v) for v in stats.values()), stats
    with torch.no_grad():
        obs = learner.actor_input(rollout.obs)
        old_lp = old_actor.log_prob(obs, rollout.actions)
        torch.testing.assert_close(old_lp, rollout.log_prob, rtol=1e-12, atol=1e-12)
        log_ratio = learner.actor.log_prob(obs, rollout.actions) - old_lp
        ratio = log_ratio.exp()
        # Independent advantages: baseline of the old critic in the statistics it was fit on.
        pooled = algo == "mappo"
        returns = rollout.reward.reshape(-1, 1) if pooled else rollout.reward
        values = old_critic(learner.critic_input(rollout)).reshape(returns.shape)
        advantages = returns - normalizer.denormalize(values)
        advantages = (advantages - advantages.mean(0)) / (advantages.std(0) + 1e-8)
        advantages = advantages.reshape(rollout.reward.shape)
        # L^CLIP of the old policy is mean(A) = 0; the update must raise it.
        gain = clipped_surrogate(ratio, advantages, learner.config.clip_ratio).mean()
    assert float(gain) > 0.01, float(gain)
    assert stats["approx_kl"] == pytest.approx(float(((ratio - 1) - log_ratio).mean()), rel=1e-9)
    assert stats["approx_kl"] > 0.0
    clip_fraction = float(((ratio - 1).abs() > learner.config.clip_ratio).double().mean())
    assert stats["clip_fraction"] == pytest.approx(clip_fraction, rel=1e-12)
    assert stats["clip_fraction"] > 0.0  # ten epochs at a large step size do reach the clip


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_critic_fits_a_fixed_rollout(algo: str) -> None:
    env, learner = _learner(algo, critic_lr=5e-3)  # HATRPO-UCB's critic step size: fewer steps
    rollout = _rollout(env, learner)
    losses = [learner.update(rollout)["value_loss"] for _ in range(25)]
    # Measured (seeds 0-3): final / first loss 0.03-0.06 (mappo), 0.16-0.22 (ippo).
    assert losses[-1] < 0.4 * losses[0], losses


def test_act_and_update_on_each_device(device: torch.device) -> None:
    env, learner = _learner("mappo", device=device)
    rollout = _rollout(env, learner)
    assert rollout.actions.device.type == device.type
    assert rollout.log_prob.shape == (TASKS, NUM_UAVS)
    stats = learner.update(rollout)
    assert all(math.isfinite(v) for v in stats.values())
    deterministic = learner.act(rollout.obs, rollout.state, deterministic=True)
    assert torch.equal(deterministic.log_prob, torch.zeros_like(deterministic.log_prob))


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("policy", "categorical"),
        ("critic_input", "global"),
        ("parameter_sharing", "yes"),
        ("optimizer", "adamw"),
        ("clip_ratio", 0.0),
        ("actor_lr", -1e-3),
        ("ppo_epochs", 0),
        ("minibatches", 1.5),
        ("entropy_coef", -0.01),
        ("value_clip", -0.2),
    ],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PPOConfig(**{field: value})


@pytest.mark.parametrize(
    ("algo", "sharing", "critic_input"),
    [("mappo", True, "state"), ("ippo", False, "observation")],
)
def test_registry_presets(algo: str, sharing: bool, critic_input: str) -> None:
    config = build_config(algo, None, ["scenario.num_uavs=3", "learner.hidden_sizes=[16,16]"])
    assert isinstance(config.learner, PPOConfig)
    assert config.learner.parameter_sharing is sharing
    assert config.learner.critic_input == critic_input
    assert config.learner.policy == "gaussian"
    assert (config.env.observation, config.env.global_state) == ("enhanced", "ep")
    assert get_algorithm(algo).description
    assert isinstance(build_learner(config, make_env(config, 2, seed=0)), PPO)


# ----------------------------------------------------------------------------- learning
def _learning_curve(
    algo: str, overrides: list[str], epochs: int
) -> tuple[dict[str, float], float, dict[str, float]]:
    """Initial deterministic eval metrics, initial stochastic train reward, final eval metrics."""
    config = build_config(algo, None, overrides)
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


# Measured (seeds 0-2, 40 epochs of 128 tasks, hidden 16 x 16, ~1.5 s each):
#   mappo: initial eval reward 60-70 (one shared net: all UAVs near the box centre, ~4-5.5
#          violated pairs), final ~91 (gain 21-31), initial stochastic reward ~69-71.
#   ippo:  initial eval reward 81-86 (per-agent nets spread the UAVs, ~0.8-1.8 violated pairs),
#          final ~91.3 (gain 5-10), initial stochastic ~69-71.
#   Violated pairs fall to <= 0.02 for both.
@pytest.mark.parametrize(("algo", "eval_gain"), [("mappo", 12.0), ("ippo", 2.5)])
def test_learns_small_scenario(algo: str, eval_gain: float) -> None:
    initial, stochastic, final = _learning_curve(
        algo,
        [
            "scenario.num_uavs=4",
            "tasks_per_epoch=128",
            "eval_tasks=256",
            "learner.hidden_sizes=[16,16]",
            "seed=0",
        ],
        epochs=40,
    )
    assert final["eval/reward"] - initial["eval/reward"] > eval_gain, (initial, final)
    assert final["eval/reward"] - stochastic > 12.0, (stochastic, final)
    assert final["eval/violations"] < 0.2 * initial["eval/violations"], (initial, final)


# Measured (seed 0, 300 epochs of 200 tasks, N = 16, ~30 s each alone): mappo eval reward
# -66.5 -> 91.7, violated pairs 111 -> 0.14; ippo 44.5 -> 91.8, violated pairs 34 -> 0.02;
# initial stochastic reward ~67.6 for both.
@pytest.mark.slow
@pytest.mark.parametrize(("algo", "eval_gain"), [("mappo", 100.0), ("ippo", 25.0)])
def test_learns_paper_scenario(algo: str, eval_gain: float) -> None:
    initial, stochastic, final = _learning_curve(
        algo, ["tasks_per_epoch=200", "eval_tasks=256", "seed=0"], epochs=300
    )
    assert final["eval/reward"] - initial["eval/reward"] > eval_gain, (initial, final)
    assert final["eval/reward"] - stochastic > 15.0, (stochastic, final)
    assert final["eval/violations"] < 0.02 * initial["eval/violations"], (initial, final)
