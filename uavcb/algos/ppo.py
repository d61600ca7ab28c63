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

R runs (seeds) train at once on stacked networks (:class:`~uavcb.algos.common.OnPolicyLearner`);
each run shuffles its own minibatches, so its numbers are those it gets alone.

Statistics follow the networks: a shared network pools all agents' samples (one value
normaliser, one advantage standardisation, one loss mean over ``B N`` samples, as in Yu et al.'s
code); per-agent networks keep them per agent, so each agent is an independent PPO learner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from uavcb.algos.base import EnvSpec, Rollout
from uavcb.algos.common import (
    OPTIMIZERS,
    OnPolicyConfig,
    OnPolicyLearner,
    clip_grad_norm_per_agent,
    column_mean,
    make_optimizer,
    minibatch_orders,
    per_run_means,
    scaled_step,
)
from uavcb.validation import check_choice, check_int, check_non_negative, check_positive

__all__ = ["PPOConfig", "PPO", "clipped_surrogate"]

CRITIC_INPUTS = ("state", "observation")
"""What the critic reads: the env's global state or the agent's local observation."""


@dataclass(frozen=True, kw_only=True)
class PPOConfig(OnPolicyConfig):
    """MAPPO / IPPO hyperparameters; defaults from MAPPO's code (Yu et al. 2021; HARL's mappo.yaml).

    The paper (Sec. 5.2) says only that its baselines were "tuned continuously"; these are the
    published defaults, not the paper's (unreported) tuned values. The networks, the action
    distribution and the critic's regression are :class:`~uavcb.algos.common.OnPolicyConfig`'s
    fields.
    """

    policy: str = "gaussian"
    """Action distribution: 'gaussian' (conventional MAPPO / IPPO) or 'beta'."""
    parameter_sharing: bool = True
    """One actor and one critic for all agents with one-hot agent ids (MAPPO), or one per agent
    (IPPO)."""
    critic_input: str = "state"
    """Critic input: 'state' (global state, MAPPO) or 'observation' (local, IPPO)."""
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
    optimizer: str = "adam"
    """Optimiser of actor and critic: adam, sgd, adagrad or rmsprop."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(self, "critic_input", CRITIC_INPUTS)
        check_choice(self, "optimizer", OPTIMIZERS)
        if not isinstance(self.parameter_sharing, bool):
            raise ValueError(f"parameter_sharing must be a bool, got {self.parameter_sharing!r}")
        check_positive(self, "clip_ratio", "actor_lr", "critic_lr")
        check_int(self, "ppo_epochs", "minibatches")
        check_non_negative(self, "entropy_coef")


def clipped_surrogate(ratio: Tensor, advantages: Tensor, clip: float | Tensor) -> Tensor:
    """PPO's clipped surrogate ``min(rho A, clip(rho, 1 - eps, 1 + eps) A)``, element by element.

    Args:
        ratio: ``[...]`` probability ratios ``rho = pi_theta(a | o) / pi_old(a | o)``.
        advantages: ``[...]`` advantages ``A`` (same shape).
        clip: ``eps``, or a tensor that broadcasts against ``ratio`` (e.g. ``[R G]``, one per
            column of ``[M, R G]``: the runs of one batch).

    Returns:
        ``[...]`` per-sample objective (to be maximised; its mean is ``L^CLIP``).
    """
    if isinstance(clip, Tensor):
        clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
    else:
        clipped = ratio.clamp(1.0 - clip, 1.0 + clip)
    return torch.minimum(ratio * advantages, clipped * advantages)


class PPO(OnPolicyLearner):
    """MAPPO (shared networks, agent ids) or IPPO (stacked per-agent networks).

    Args:
        spec: sizes of the game.
        config: hyperparameters.
        seed: seed of the weight initialisation (``seed``) and of all sampling (``seed + 1``:
            actions, minibatch order), or one per run to train R runs at once.
        device, dtype: where and in which precision the networks live.
    """

    config: PPOConfig
    checkpointed = ("actor", "critic", "actor_optimizer", "critic_optimizer", "value_normalizer")
    """Attributes saved in checkpoints (with the sampling generator)."""
    batch_values = ("actor_lr", "critic_lr", "clip_ratio", "entropy_coef")
    """The learning rates, the clip and the entropy weight may differ between the runs of a
    batch."""

    def __init__(
        self,
        spec: EnvSpec,
        config: PPOConfig,
        seed: int | Sequence[int] = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.spec, self.config = spec, config
        self.n_networks = 1 if config.parameter_sharing else spec.num_agents
        """Rows of the stacked networks: 1 (shared by all agents) or N."""
        id_dim = spec.num_agents if config.parameter_sharing else 0
        critic_dim = spec.state_dim if config.critic_input == "state" else spec.obs_dim
        self._build(
            self.n_networks,
            spec.obs_dim + id_dim,
            critic_dim + id_dim,
            action_dim=spec.action_dim,
            critic_optimizer=config.optimizer,
            critic_lr=config.critic_lr,
            critic_epochs=config.ppo_epochs,
            critic_minibatches=config.minibatches,
            seed=seed,
            device=device,
            dtype=dtype,
        )
        self.agent_ids = torch.eye(spec.num_agents, device=self.device, dtype=dtype)
        """``[N, N]`` one-hot agent ids appended to shared networks' inputs."""
        self.actor_optimizer = make_optimizer(
            config.optimizer, self.actor.parameters(), config.actor_lr
        )

    # ------------------------------------------------------------------ inputs
    def _with_ids(self, x: Tensor) -> Tensor:
        """``[B, C, D]`` -> ``[B, C, D + N]`` with each column's one-hot agent id (shared
        networks only); ``C`` is N (run-major batches) or R N (columns)."""
        if not self.config.parameter_sharing:
            return x
        ids = self.agent_ids.repeat(x.shape[1] // self.spec.num_agents, 1)
        return torch.cat((x, ids.expand(x.shape[0], -1, -1)), dim=-1)

    def actor_input(self, obs: Tensor) -> Tensor:
        """What the actor reads for observations ``obs [B, C, O]``."""
        return self._with_ids(obs)

    def critic_input(self, rollout: Rollout) -> Tensor:
        """What the critic reads: global state ``[R T, N, S]`` or observation ``[R T, N, O]``."""
        source = rollout.state if self.config.critic_input == "state" else rollout.obs
        return self._with_ids(source)

    def _per_network(self, x: Tensor) -> Tensor:
        """Run-major ``[R T, N, ...]`` -> ``[T N / G, R G, ...]``: the samples of each of the
        R runs' G networks.

        A shared network (``G = 1``) pools all its run's agents' samples into one column, as Yu
        et al.'s code does (one value statistic, one advantage standardisation, one loss mean,
        minibatches mixing agents); per-agent networks (``G = N``) keep one column per agent.
        """
        runs = self.n_runs
        per_run = x.unflatten(0, (runs, -1))  # [R, T, N, ...]
        per_run = per_run.reshape(runs, -1, self.n_networks, *x.shape[2:])
        return per_run.transpose(0, 1).flatten(1, 2)

    # ------------------------------------------------------------------ learning
    def _critic_batch(self, rollout: Rollout) -> tuple[Tensor, Tensor]:
        """The critic's inputs and the returns viewed per network, ``[M, R G, ...]`` with
        ``M = T N / G`` samples of each network (:meth:`_per_network`)."""
        return self._per_network(self.critic_input(rollout)), self._per_network(rollout.reward)

    def _update_actor(self, rollout: Rollout, advantages: Tensor) -> list[dict[str, float]]:
        """``ppo_epochs`` passes of minibatch gradient steps on ``-(L^CLIP + c_H H)``.

        Args:
            rollout: the batch; actor inputs ``[M, R G, O (+N)]``, actions ``[M, R G, A]`` and
                their behaviour log-probabilities ``[M, R G]`` [nats] are viewed per network.
            advantages: ``[M, R G]`` (standardised) advantages.

        Returns:
            Per run: ``policy_loss``, ``entropy``, ``approx_kl``, ``clip_fraction`` and
            ``actor_grad_norm``.
        """
        cfg, head, runs = self.config, self.actor.head, self.n_runs
        obs = self._per_network(self.actor_input(rollout.obs))
        actions = self._per_network(rollout.actions)
        old_log_prob = self._per_network(rollout.log_prob)
        samples, networks = obs.shape[0], obs.shape[1]
        columns = torch.arange(networks, device=obs.device)
        size = math.ceil(samples / cfg.minibatches)
        clip = self.row_value("clip_ratio")  # eps, or each column's [R G]
        entropy_coef = self.row_value("entropy_coef")  # c_H, or each column's [R G]
        policy_losses: list[Tensor] = []
        entropies: list[list[float]] = []
        norms: list[Tensor] = []
        for _ in range(cfg.ppo_epochs):
            order = minibatch_orders(self.generators, samples, obs.device)
            order = order.repeat_interleave(self.n_networks, dim=1)  # [M, R G]
            policy_losses.clear()
            entropies.clear()
            for start in range(0, samples, size):
                index = order[start : start + size]
                params = self.actor(obs[index, columns])
                log_ratio = (
                    head.log_prob(params, actions[index, columns]) - old_log_prob[index, columns]
                )
                surrogate = clipped_surrogate(log_ratio.exp(), advantages[index, columns], clip)
                entropy = head.entropy(params)  # [m, R G] nats
                # Each network maximises the mean over its own samples; summing the means keeps
                # the networks' gradients independent (their rows of the stacked weights).
                surrogate_means = column_mean(surrogate, runs)
                policy_loss = -surrogate_means.sum()
                # each column's weight: the same gradient as c_H times the sum of the means
                loss = policy_loss - (entropy_coef * column_mean(entropy, runs)).sum()
                self.actor_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                norms.append(
                    clip_grad_norm_per_agent(self.actor, cfg.max_grad_norm, runs)
                    .view(runs, -1)
                    .mean(1)
                )
                scaled_step(self.actor_optimizer, self.actor, self.row_lrs.get("actor_lr"))
                policy_losses.append(-surrogate_means.detach().view(runs, -1).sum(1))
                entropies.append(per_run_means(entropy, runs))
        with torch.no_grad():  # how far this update moved the policy, on the whole batch
            log_ratio = self.actor.log_prob(obs, actions) - old_log_prob
            ratio = log_ratio.exp()
            approx_kl = per_run_means((ratio - 1.0) - log_ratio, runs)  # k3 of KL(old || new)
            clip_fraction = per_run_means(((ratio - 1.0).abs() > clip).to(ratio.dtype), runs)
        return [
            {
                "policy_loss": sum(float(loss[run]) / self.n_networks for loss in policy_losses)
                / len(policy_losses),
                "entropy": sum(entropy[run] for entropy in entropies) / len(entropies),
                "approx_kl": approx_kl[run],
                "clip_fraction": clip_fraction[run],
                "actor_grad_norm": sum(float(norm[run]) for norm in norms) / len(norms),
            }
            for run in range(runs)
        ]
