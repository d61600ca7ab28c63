"""MAPPO and IPPO (paper Sec. 5.2 baselines): one PPO learner, configured.

Proximal policy optimisation (Schulman et al. 2017) maximises, for each agent ``i``, the clipped
surrogate

    L_i(theta) = E[ min(rho_i A_i, clip(rho_i, 1 - eps, 1 + eps) A_i) ] + c_H E[ H(pi_theta) ],
    rho_i = pi_theta(a_i | o_i) / pi_old(a_i | o_i),

by a few epochs of Adam on the batch, with a critic regressed on the returns by the clipped value
loss. Episodes are one slot, so the return is the reward and ``A_i = r_i - V(s_i)`` (no GAE).

* ``parameter_sharing=True`` is MAPPO (Yu et al. 2021, "The Surprising Effectiveness of PPO in
  Cooperative Multi-Agent Games"): ONE actor and ONE critic for all agents, each agent's input
  extended by its one-hot id; the critic sees the global state (registry preset ``mappo``).
* ``parameter_sharing=False`` is IPPO (de Witt et al. 2020, "Is Independent Learning All You Need
  in the StarCraft Multi-Agent Challenge?"): every agent has its own actor and its own critic on
  its local observation (registry preset ``ippo``).

Statistics follow the networks: a shared network pools all agents' samples (one value
normaliser, one advantage standardisation, one loss mean over ``B N`` samples, as in Yu et al.'s
code); per-agent networks keep them per agent, so each agent is an independent PPO learner.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import Tensor

from uavcb.algos.base import CheckpointMixin, EnvSpec, PolicyOutput, Rollout
from uavcb.algos.common import (
    OPTIMIZERS,
    ValueNormalizer,
    clip_grad_norm_per_agent,
    fit_critic,
    make_optimizer,
    one_slot_advantages,
)
from uavcb.policies.actor import StackedActor
from uavcb.policies.critic import StackedCritic
from uavcb.policies.heads import HEADS
from uavcb.validation import (
    check_choice,
    check_int,
    check_non_negative,
    check_positive,
    check_widths,
)

__all__ = ["PPOConfig", "PPO", "clipped_surrogate"]

CRITIC_INPUTS = ("state", "observation")
"""What the critic reads: the env's global state or the agent's local observation."""


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """MAPPO / IPPO hyperparameters; defaults from MAPPO's code (Yu et al. 2021; HARL's mappo.yaml).

    The paper (Sec. 5.2) says only that its baselines were "tuned continuously"; these are the
    published defaults, not the paper's (unreported) tuned values.
    """

    policy: str = "gaussian"
    """Action distribution: 'gaussian' (conventional MAPPO / IPPO) or 'beta'."""
    parameter_sharing: bool = True
    """One actor and one critic for all agents with one-hot agent ids (MAPPO), or one per agent
    (IPPO)."""
    critic_input: str = "state"
    """Critic input: 'state' (global state, MAPPO) or 'observation' (local, IPPO)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of actors and critics (as HATRPO-UCB: 2 x 64 ReLU)."""
    actor_output_gain: float = 0.01
    """Orthogonal-init gain of the actor output layer (Yu et al.: 0.01)."""
    gaussian_init_std: float = 0.25
    """Initial standard deviation of the Gaussian policy [action units] (as HATRPO)."""
    clip_ratio: float = 0.2
    """PPO clip eps of the probability ratio (Yu et al.: 0.2)."""
    ppo_epochs: int = 5
    """Passes of actor and critic over each batch (HARL's MAPPO: 5; Yu et al.: <= 10 on hard
    tasks)."""
    minibatches: int = 1
    """Minibatches per pass, actor and critic (Yu et al.: 1)."""
    actor_lr: float = 5e-4
    """Actor Adam learning rate (Yu et al.: 5e-4)."""
    critic_lr: float = 5e-4
    """Critic learning rate (Yu et al.: 5e-4)."""
    entropy_coef: float = 0.01
    """Weight c_H of the entropy bonus [1 / nat] (Yu et al. and HARL, continuous tasks too:
    0.01)."""
    value_clip: float = 0.2
    """Clip parameter of the value loss (Yu et al.: 0.2)."""
    huber_delta: float = 10.0
    """Huber width of the value loss; 0 = squared error (Yu et al.: 10)."""
    max_grad_norm: float = 10.0
    """Max gradient norm of each network (a shared one as a whole; Yu et al.: 10)."""
    value_normalization: bool = True
    """Regress normalised value targets (Yu et al.'s ValueNorm)."""
    normalize_advantages: bool = True
    """Standardise advantages over the batch (per network: pooled when shared)."""
    optimizer: str = "adam"
    """Optimiser of actor and critic: adam, sgd, adagrad or rmsprop."""

    def __post_init__(self) -> None:
        check_choice(self, "policy", HEADS)
        check_choice(self, "critic_input", CRITIC_INPUTS)
        check_choice(self, "optimizer", OPTIMIZERS)
        if not isinstance(self.parameter_sharing, bool):
            raise ValueError(f"parameter_sharing must be a bool, got {self.parameter_sharing!r}")
        check_widths(self, "hidden_sizes")
        check_positive(
            self,
            "actor_output_gain",
            "gaussian_init_std",
            "clip_ratio",
            "actor_lr",
            "critic_lr",
            "max_grad_norm",
        )
        check_int(self, "ppo_epochs", "minibatches")
        check_non_negative(self, "entropy_coef", "value_clip", "huber_delta")


def clipped_surrogate(ratio: Tensor, advantages: Tensor, clip: float) -> Tensor:
    """PPO's clipped surrogate ``min(rho A, clip(rho, 1 - eps, 1 + eps) A)``, element by element.

    Args:
        ratio: ``[...]`` probability ratios ``rho = pi_theta(a | o) / pi_old(a | o)``.
        advantages: ``[...]`` advantages ``A`` (same shape).
        clip: ``eps``.

    Returns:
        ``[...]`` per-sample objective (to be maximised; its mean is ``L^CLIP``).
    """
    return torch.minimum(ratio * advantages, ratio.clamp(1.0 - clip, 1.0 + clip) * advantages)


class PPO(CheckpointMixin):
    """MAPPO (shared networks, agent ids) or IPPO (stacked per-agent networks).

    Args:
        spec: sizes of the game.
        config: hyperparameters.
        seed: seed of the weight initialisation (``seed``) and of all sampling (``seed + 1``:
            actions, minibatch order).
        device, dtype: where and in which precision the networks live.
    """

    checkpointed = ("actor", "critic", "actor_optimizer", "critic_optimizer", "value_normalizer")
    """Attributes saved in checkpoints (with the sampling generator)."""

    def __init__(
        self,
        spec: EnvSpec,
        config: PPOConfig,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.spec, self.config = spec, config
        self.device = torch.device(device)
        self.n_networks = 1 if config.parameter_sharing else spec.num_agents
        """Rows of the stacked networks: 1 (shared by all agents) or N."""
        id_dim = spec.num_agents if config.parameter_sharing else 0
        critic_dim = spec.state_dim if config.critic_input == "state" else spec.obs_dim
        init = torch.Generator().manual_seed(seed)
        head_options = {"init_std": config.gaussian_init_std} if config.policy == "gaussian" else {}
        self.actor = StackedActor(
            self.n_networks,
            spec.obs_dim + id_dim,
            spec.action_dim,
            config.policy,
            config.hidden_sizes,
            config.actor_output_gain,
            head_options=head_options,
            generator=init,
        )
        self.critic = StackedCritic(
            self.n_networks, critic_dim + id_dim, config.hidden_sizes, generator=init
        )
        self.actor.to(device=self.device, dtype=dtype)
        self.critic.to(device=self.device, dtype=dtype)
        self.agent_ids = torch.eye(spec.num_agents, device=self.device, dtype=dtype)
        """``[N, N]`` one-hot agent ids appended to shared networks' inputs."""
        self.value_normalizer = ValueNormalizer(self.n_networks).to(self.device)
        self.actor_optimizer = make_optimizer(
            config.optimizer, self.actor.parameters(), config.actor_lr
        )
        self.critic_optimizer = make_optimizer(
            config.optimizer, self.critic.parameters(), config.critic_lr
        )
        self.generator = torch.Generator(device=self.device).manual_seed(seed + 1)

    # ------------------------------------------------------------------ inputs
    def _with_ids(self, x: Tensor) -> Tensor:
        """``[B, N, D]`` -> ``[B, N, D + N]`` with agent i's one-hot id (shared networks only)."""
        if not self.config.parameter_sharing:
            return x
        return torch.cat((x, self.agent_ids.expand(x.shape[0], -1, -1)), dim=-1)

    def actor_input(self, obs: Tensor) -> Tensor:
        """What the actor reads for observations ``obs [B, N, O]``."""
        return self._with_ids(obs)

    def critic_input(self, rollout: Rollout) -> Tensor:
        """What the critic reads: global state ``[B, N, S]`` or observation ``[B, N, O]``."""
        source = rollout.state if self.config.critic_input == "state" else rollout.obs
        return self._with_ids(source)

    def _per_network(self, x: Tensor) -> Tensor:
        """``[B, N, ...]`` -> ``[B N / G, G, ...]``: the samples of each of the G networks.

        A shared network (``G = 1``) pools all agents' samples into one column, as Yu et al.'s
        code does (one value statistic, one advantage standardisation, one loss mean, minibatches
        mixing agents); per-agent networks (``G = N``) keep one column per agent (the reshape is
        then the identity).
        """
        return x.reshape(-1, self.n_networks, *x.shape[2:])

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Sample (or take the mean of) each agent's policy at ``obs [B, N, O]``."""
        inputs = self.actor_input(obs)
        if deterministic:
            actions = self.actor.deterministic(inputs)
            return PolicyOutput(
                actions, torch.zeros(actions.shape[:-1], dtype=actions.dtype, device=actions.device)
            )
        actions, log_prob = self.actor.sample(inputs, self.generator)
        return PolicyOutput(actions, log_prob)

    # ------------------------------------------------------------------ learning
    def update(self, rollout: Rollout) -> dict[str, float]:
        """One PPO iteration: values -> advantages -> clipped-surrogate epochs -> critic epochs.

        Every tensor is viewed per network, ``[M, G, ...]`` with ``M = B N / G`` samples of each
        of the ``G`` networks (:meth:`_per_network`).

        Returns:
            ``policy_loss``, ``entropy``, ``approx_kl``, ``clip_fraction``, ``value_loss``,
            ``actor_grad_norm``, ``critic_grad_norm`` and the two update timers.
        """
        cfg = self.config
        tick = time.perf_counter()
        value_input = self._per_network(self.critic_input(rollout))  # [M, G, S (+N)]
        returns = self._per_network(rollout.reward)  # [M, G]; one slot: return = reward
        with torch.no_grad():
            advantages, targets = one_slot_advantages(
                self.critic(value_input),
                returns,
                self.value_normalizer if cfg.value_normalization else None,
                cfg.normalize_advantages,
            )
        actor_stats = self._update_actor(
            self._per_network(self.actor_input(rollout.obs)),
            self._per_network(rollout.actions),
            self._per_network(rollout.log_prob),
            advantages,
        )
        tock = time.perf_counter()
        critic_stats = fit_critic(
            self.critic,
            self.critic_optimizer,
            value_input,
            targets,
            epochs=cfg.ppo_epochs,
            minibatches=cfg.minibatches,
            value_clip=cfg.value_clip,
            huber_delta=cfg.huber_delta or None,
            max_grad_norm=cfg.max_grad_norm,
            generator=self.generator,
        )
        done = time.perf_counter()
        return {
            **actor_stats,
            **critic_stats,
            "timers/actor_update_s": tock - tick,
            "timers/critic_update_s": done - tock,
        }

    def _update_actor(
        self, obs: Tensor, actions: Tensor, old_log_prob: Tensor, advantages: Tensor
    ) -> dict[str, float]:
        """``ppo_epochs`` passes of minibatch gradient steps on ``-(L^CLIP + c_H H)``.

        Args:
            obs: ``[M, G, O (+N)]`` actor inputs.
            actions: ``[M, G, A]`` actions taken.
            old_log_prob: ``[M, G]`` their log-probabilities under the behaviour policy [nats].
            advantages: ``[M, G]`` (standardised) advantages.
        """
        cfg, head = self.config, self.actor.head
        samples = obs.shape[0]
        size = math.ceil(samples / cfg.minibatches)
        policy_losses: list[float] = []
        entropies: list[float] = []
        norms: list[float] = []
        for _ in range(cfg.ppo_epochs):
            order = torch.randperm(samples, generator=self.generator, device=self.generator.device)
            order = order.to(obs.device)
            policy_losses.clear()
            entropies.clear()
            for start in range(0, samples, size):
                index = order[start : start + size]
                params = self.actor(obs[index])
                log_ratio = head.log_prob(params, actions[index]) - old_log_prob[index]
                surrogate = clipped_surrogate(log_ratio.exp(), advantages[index], cfg.clip_ratio)
                entropy = head.entropy(params)  # [m, G] nats
                # Each network maximises the mean over its own samples; summing the G means keeps
                # the agents' gradients independent (their rows of the stacked weights).
                policy_loss = -surrogate.mean(dim=0).sum()
                loss = policy_loss - cfg.entropy_coef * entropy.mean(dim=0).sum()
                self.actor_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                norms.append(float(clip_grad_norm_per_agent(self.actor, cfg.max_grad_norm).mean()))
                self.actor_optimizer.step()
                policy_losses.append(float(policy_loss.detach()) / self.n_networks)
                entropies.append(float(entropy.detach().mean()))
        with torch.no_grad():  # how far this update moved the policy, on the whole batch
            log_ratio = self.actor.log_prob(obs, actions) - old_log_prob
            ratio = log_ratio.exp()
            approx_kl = ((ratio - 1.0) - log_ratio).mean()  # k3 estimate of KL(old || new)
            clip_fraction = ((ratio - 1.0).abs() > cfg.clip_ratio).to(ratio.dtype).mean()
        return {
            "policy_loss": sum(policy_losses) / len(policy_losses),
            "entropy": sum(entropies) / len(entropies),
            "approx_kl": float(approx_kl),
            "clip_fraction": float(clip_fraction),
            "actor_grad_norm": sum(norms) / len(norms),
        }
