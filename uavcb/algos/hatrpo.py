"""HATRPO and HATRPO-UCB (paper Sec. 4.2, Algorithm 1): one learner, configured.

Heterogeneous-agent TRPO (Kuba et al. 2022) updates the agents one after another in a random
order. Agent ``i_k`` maximises the surrogate weighted by the compound ratio of the agents
already updated in this iteration (Eq. 19, 21-22: ``eq:practical_policy_update_of_HATRPO``,
``eq:the_computation_of_gradient``, ``eq:M``)

    L(theta) = E[ M_{i_{1:k-1}} pi_theta(a | o) / pi_old(a | o) A ],
    M_{i_{1:k-1}} = prod_{j<k} pi_new_{i_j}(a_{i_j} | o_{i_j}) / pi_old_{i_j}(a_{i_j} | o_{i_j}),

subject to ``KL(pi_old || pi_theta) <= delta``: a natural-gradient step ``sqrt(2 delta /
s^T H s) s`` with ``s = H^-1 g`` by conjugate gradient (Eq. 20,
``eq:closed_form_policy_update_of_HATRPO``), then a backtracking line search.

R runs train at once (:class:`~uavcb.algos.common.OnPolicyLearner`): at step ``k`` every run
updates the ``k``-th agent of its own random order, all R in one batched trust-region step
(fixed-iteration conjugate gradient and line search, each run accepting or rejecting its own
step, :mod:`uavcb.algos.trust_region`).

HATRPO-UCB is this learner with a Beta policy, the enhanced observation and the agent-specific
global state (registry preset ``hatrpo-ucb``); plain HATRPO uses a Gaussian policy and the EP
state (preset ``hatrpo``). Each agent has its own critic on its own reward; episodes are one
slot, so the return is the reward and ``A_i = r_i - V_i(s_i)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from uavcb.algos.base import EnvSpec, Rollout
from uavcb.algos.common import OPTIMIZERS, OnPolicyConfig, OnPolicyLearner, per_run_means
from uavcb.algos.trust_region import (
    LineSearchResult,
    backtracking_line_search,
    fisher_vector_product,
    gauss_newton_fvp,
    natural_step,
    row_dot,
)
from uavcb.policies.actor import AgentLinearisation
from uavcb.validation import check_choice, check_int, check_non_negative, check_positive

__all__ = ["HATRPOConfig", "HATRPO"]


@dataclass(frozen=True, kw_only=True)
class HATRPOConfig(OnPolicyConfig):
    """HATRPO(-UCB) hyperparameters; defaults from the paper (Sec. 5.1, Table II) and HARL.

    The networks, the action distribution and the critic's regression are
    :class:`~uavcb.algos.common.OnPolicyConfig`'s fields.
    """

    max_kl: float = 0.001
    """KL threshold delta of the trust region (Sec. 5.1)."""
    cg_iterations: int = 10
    """Conjugate-gradient iterations (HARL default)."""
    fvp_damping: float = 0.1
    """Damping added to the Fisher-vector product (HARL default)."""
    fvp: str = "gauss_newton"
    """Fisher-vector product: 'gauss_newton' (closed-form Fisher, fast) or 'autograd' (double
    backpropagation of the KL, HARL's way); the same matrix at the old policy."""
    line_search_steps: int = 10
    """Backtracking line-search steps (Table II)."""
    accept_ratio: float = 0.5
    """Accept ratio of loss improvement (Table II)."""
    backtrack_decay: float = 0.5
    """Step fraction decay between line-search steps (the original TRPO's 0.5; HARL's hatrpo.yaml
    sets backtrack_coeff 0.8, see docs/assumptions.md)."""
    critic_optimizer: str = "adam"
    """Critic optimiser: adam, sgd, adagrad or rmsprop (Fig. 9a)."""
    critic_lr: float = 0.005
    """Critic learning rate (Sec. 5.1)."""
    critic_epochs: int = 5
    """Critic passes over each batch (HARL default)."""
    critic_minibatches: int = 1
    """Critic minibatches per pass (HARL default)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(self, "critic_optimizer", OPTIMIZERS)
        check_choice(self, "fvp", ("gauss_newton", "autograd"))
        check_positive(self, "max_kl", "critic_lr")
        check_int(self, "cg_iterations", "line_search_steps", "critic_epochs", "critic_minibatches")
        check_non_negative(self, "fvp_damping", "accept_ratio")
        if not 0 < self.backtrack_decay < 1:
            raise ValueError(f"backtrack_decay must be in (0, 1), got {self.backtrack_decay!r}")


class HATRPO(OnPolicyLearner):
    """Per-agent actors and critics (stacked weights) trained by sequential trust-region steps.

    Args:
        spec: sizes of the game.
        config: hyperparameters.
        seed: seed of the weight initialisation and of all sampling (actions, permutations), or
            one per run to train R runs at once.
        device, dtype: where and in which precision the networks live.
    """

    config: HATRPOConfig
    checkpointed = ("actor", "critic", "critic_optimizer", "value_normalizer")
    """Attributes saved in checkpoints (with the sampling generator)."""
    batch_values = ("max_kl", "critic_lr", "fvp_damping", "accept_ratio", "backtrack_decay")
    """The KL radius, the critic's learning rate, the damping and the line search's acceptance
    ratio and decay may differ between the runs of a batch."""

    def __init__(
        self,
        spec: EnvSpec,
        config: HATRPOConfig,
        seed: int | Sequence[int] = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.spec, self.config = spec, config
        self._build(
            spec.num_agents,
            spec.obs_dim,
            spec.state_dim,
            action_dim=spec.action_dim,
            critic_optimizer=config.critic_optimizer,
            critic_lr=config.critic_lr,
            critic_epochs=config.critic_epochs,
            critic_minibatches=config.critic_minibatches,
            seed=seed,
            device=device,
            dtype=dtype,
        )
        self.last_permutation: Tensor | None = None
        """``[R, N]`` each run's agent order in the last update."""
        self.last_compound_ratios: list[Tensor] = []
        """``[R, T]`` compound ratio ``M`` each step of the last update weighted with."""

    # ------------------------------------------------------------------ learning
    def _critic_batch(self, rollout: Rollout) -> tuple[Tensor, Tensor]:
        """Each agent's critic reads its global state: columns ``[T, R N, S]`` and ``[T, R N]``."""
        return self.columns(rollout.state), self.columns(rollout.reward)

    def _update_actor(self, rollout: Rollout, advantages: Tensor) -> list[dict[str, float]]:
        """Sequential trust-region steps in each run's random agent order (Algorithm 1,
        Eq. 19-22); step ``k`` updates every run's ``k``-th agent at once.

        Args:
            rollout: run-major ``[R T, N, ...]``.
            advantages: ``[T, R N]`` columns.
        """
        head, n, runs = self.actor.head, self.spec.num_agents, self.n_runs
        obs, actions = self.columns(rollout.obs), self.columns(rollout.actions)
        with torch.no_grad():
            old_params = self.actor(obs)  # [T, R N, A, 2], the policy that acted
            old_log_prob = head.log_prob(old_params, actions)  # [T, R N]
        tasks = old_log_prob.shape[0]
        compound = old_log_prob.new_ones(runs, tasks)  # M_{i_{1:0}} = 1, [R, T]
        permutation = torch.stack(
            [torch.randperm(n, generator=g, device=g.device).cpu() for g in self.generators]
        )  # [R, N]
        self.last_permutation = permutation
        # the actor rows in step order: step k updates row r N + permutation[r, k] of each run r
        order = (permutation.t() + n * torch.arange(runs)).reshape(-1)  # [N R]

        def in_step_order(x: Tensor) -> Tensor:
            """Columns ``[T, R N, ...]`` -> ``[N, R, T, ...]``: step ``k``'s agents at ``[k]``,
            each ``[R, T, ...]`` block contiguous (one gather for the whole update)."""
            return x.transpose(0, 1)[order.to(x.device)].unflatten(0, (n, runs))

        step_obs, step_actions = in_step_order(obs), in_step_order(actions)
        step_old_params, step_old_lp = in_step_order(old_params), in_step_order(old_log_prob)
        step_advantages = in_step_order(advantages)
        thetas = self.actor.flat_agent_params(order.tolist()).unflatten(0, (n, runs))  # [N, R, P]
        self.last_compound_ratios = []
        results: list[LineSearchResult] = []
        for k in range(n):
            old_lp = step_old_lp[k]
            self.last_compound_ratios.append(compound)
            weighted_advantage = compound * step_advantages[k]  # M A, Eq. 21
            result, new_lp = self._trust_region_step(
                thetas[k],
                step_obs[k],
                step_actions[k],
                step_old_params[k],
                old_lp,
                weighted_advantage,
            )
            compound = compound * torch.exp(new_lp - old_lp)  # M_{i_{1:k}}, Eq. 22
            results.append(result)
        # no step reads the stacked actor: every agent's new parameters are written at once
        self.actor.set_flat_agent_params(
            order.tolist(), torch.cat([result.params for result in results])
        )
        entropy = self.actor.entropy(obs).detach()  # [T, R N]
        per_step = {  # [R][N]: each run's value of every step
            name: torch.stack([getattr(result, name) for result in results]).double().t().tolist()
            for name in ("kl", "step_fraction", "accepted", "improvement")
        }
        stats = []
        for run, run_entropy in enumerate(per_run_means(entropy, runs)):
            kls = per_step["kl"][run]
            stats.append(
                {
                    "actor_kl": sum(kls) / n,
                    "actor_kl_max": max(kls),
                    "actor_step_fraction": sum(per_step["step_fraction"][run]) / n,
                    "actor_accept_rate": sum(per_step["accepted"][run]) / n,
                    "actor_surrogate_gain": sum(per_step["improvement"][run]) / n,
                    "policy_entropy": run_entropy,
                }
            )
        return stats

    def _trust_region_step(
        self,
        theta: Tensor,
        obs: Tensor,
        actions: Tensor,
        old: Tensor,
        old_log_prob: Tensor,
        weighted_advantage: Tensor,
    ) -> tuple[LineSearchResult, Tensor]:
        """The natural-gradient steps and line searches of one agent of each run (Eq. 19-20).

        Args:
            theta: ``[R, P]`` the agents' flat parameters (contiguous rows).
            obs: ``[R, T, O]`` the agents' observations.
            actions: ``[R, T, A]`` their actions.
            old: ``[R, T, A, 2]`` their old distribution parameters.
            old_log_prob: ``[R, T]`` log-probabilities of ``actions`` under ``old``.
            weighted_advantage: ``[R, T]`` compound ratio times advantage, ``M A``.

        Returns:
            The line-search result (its ``params`` are to be loaded into the agents' rows) and
            the ``[R, T]`` log-probabilities of ``actions`` under those parameters.
        """
        cfg, head = self.config, self.actor.head

        def surrogate(log_prob: Tensor) -> Tensor:
            ratio = torch.exp(log_prob - old_log_prob)
            return (ratio * weighted_advantage).mean(dim=-1)  # Eq. 19, [R]

        damping = self.run_value("fvp_damping")  # or each run's [R], as the radius below
        # H = Hessian of the KL at the old policy (the Fisher information), Eq. 20
        if cfg.fvp == "gauss_newton":
            policy = AgentLinearisation(self.actor, obs, theta)
            fvp = gauss_newton_fvp(policy.jvp, policy.vjp, head.fisher(old), damping)
        else:
            leaf = theta.clone().requires_grad_()
            policy = AgentLinearisation(self.actor, obs, leaf)
            kl = head.kl(old, policy.params).mean(dim=-1).sum()  # blocks of the R runs
            fvp = fisher_vector_product(kl, [leaf], damping, flatten=lambda g: g[0])
        # g = J^T dL/dp, Eq. 21: the surrogate's gradient in the distribution parameters p,
        # back through the network
        new = policy.params.detach().requires_grad_()
        surrogate_old = surrogate(head.log_prob(new, actions))
        (surrogate_grad,) = torch.autograd.grad(surrogate_old.sum(), new)
        with torch.no_grad():
            gradient = policy.vjp(surrogate_grad).clone()  # vjp reuses its buffer
        max_kl = self.run_value("max_kl")  # delta, or each run's [R]
        step = natural_step(gradient, fvp, max_kl, cfg.cg_iterations)

        candidate_log_probs: list[Tensor] = []  # [R, T] of each candidate, in search order

        @torch.no_grad()
        def evaluate(candidate: Tensor) -> tuple[Tensor, Tensor]:
            new = AgentLinearisation(self.actor, obs, candidate).params
            candidate_log_probs.append(head.log_prob(new, actions))
            # Eq. 19 and its constraint
            return surrogate(candidate_log_probs[-1]), head.kl(old, new).mean(dim=-1)

        result = backtracking_line_search(
            evaluate,
            theta,
            step,
            row_dot(gradient, step),
            max_kl,
            steps=cfg.line_search_steps,
            accept_ratio=self.run_value("accept_ratio"),
            decay=self.run_value("backtrack_decay"),
            surrogate_old=surrogate_old.detach(),
        )
        # each run's accepted candidate's log-probabilities, computed by the search; a rejected
        # step restores the old policy (ratio 1)
        new_log_prob = torch.stack(candidate_log_probs)[
            result.accepted_at.clamp_min(0), torch.arange(len(theta), device=theta.device)
        ]
        return result, torch.where(result.accepted.unsqueeze(-1), new_log_prob, old_log_prob)
