"""MADDPG (Lowe et al. 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive
Environments"): deterministic actors, centralised Q critics, a replay buffer (paper Sec. 5
baseline).

Each agent ``i`` has a deterministic actor ``mu_i(o_i)`` in ``[0, 1]^A`` and a centralised critic
``Q_i(x, a_1, ..., a_N)``. With ``critic_input="observations"`` (Lowe et al., and the paper's
"centralised Q critics taking all observations and actions") ``x = (o_1, ..., o_N)`` for every
agent; with ``"state"`` agent ``i``'s critic reads its global state ``x_i = s_i`` instead. One
gradient step on a minibatch of joint transitions from the buffer: ::

    critic (Lowe et al. Eq. 6):  L(phi_i) = E[(Q_i(x, a) - y_i)^2],
                                 y_i = c r_i + gamma (1 - d) Q'_i(x', mu'_1(o'_1), ..., mu'_N(o'_N))
    actor  (Lowe et al. Eq. 5):  J(theta_i) = E[Q_i(x, a_1, ..., mu_i(o_i), ..., a_N)],
                                 the other agents' actions a_j taken from the buffer
    targets:                     theta' <- tau theta + (1 - tau) theta'  (also for phi')

with ``c`` = ``reward_scale``. Episodes here are one slot (``d = 1``), so ``y_i = c r_i`` and the
critic regresses the immediate reward; the general target is kept so the code stays correct for
longer episodes. All agents are updated at once through stacked per-agent weights: agent ``i``'s
loss reaches only its own rows.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import torch
from torch import Tensor

from uavcb.algos.base import CheckpointMixin, EnvSpec, PolicyOutput, Rollout
from uavcb.algos.common import NetworkConfig, clip_grad_norm_per_agent
from uavcb.algos.replay import ReplayBuffer
from uavcb.policies.stacked import StackedMLP, StackedModule
from uavcb.validation import (
    check_choice,
    check_int,
    check_non_negative,
    check_positive,
    check_unit,
)

__all__ = ["CRITIC_INPUTS", "CRITIC_DTYPES", "MADDPGConfig", "MADDPG", "td_target", "soft_update"]

CRITIC_INPUTS = ("observations", "state")
"""What the centralised critic sees besides all actions: every agent's observation, or the
agent's own global state."""

CRITIC_DTYPES = ("float32", "bfloat16")
"""Precision of the critics' matmuls: the learner's dtype, or bfloat16 autocast."""


@dataclass(frozen=True, kw_only=True)
class MADDPGConfig(NetworkConfig):
    """MADDPG hyperparameters; sources in the comments (Lowe et al. 2017 = the MADDPG paper and
    its code ``openai/maddpg``; DDPG = Lillicrap et al. 2016). The networks are
    :class:`~uavcb.algos.common.NetworkConfig`'s fields."""

    actor_lr: float = 1e-4
    """Adam learning rate of the actors (DDPG 1e-4; Lowe et al. 1e-2 on MPE, unstable here)."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critics (DDPG 1e-3)."""
    gamma: float = 0.95
    """Discount (Lowe et al.); no effect with one-slot episodes (done = 1)."""
    tau: float = 0.01
    """Soft target-update rate (Lowe et al. 0.01)."""
    reward_scale: float = 0.01
    """Factor c on rewards in the TD target: rewards ~[-20, 105] become Q ~[-0.2, 1.05]."""
    buffer_capacity: int = 100_000
    """Replay capacity in joint transitions (one task's slot each): 500 epochs of 200 tasks."""
    batch_size: int = 1024
    """Minibatch of joint transitions per gradient step (Lowe et al. 1024)."""
    updates_per_epoch: int = 5
    """Gradient steps (critic, actor, targets) per epoch: 25.6 draws per new transition at 200
    tasks (Lowe et al.: one 1024-step per 100 env steps, ~10); 10 or 20 learned no better."""
    warmup_transitions: int = 1000
    """Uniform random actions and no updates until the buffer holds this many transitions."""
    exploration_std: float = 0.1
    """Std of the Gaussian exploration noise, action units (0.1: 10 m across the paper's 100 m
    box, 2 m in height; CleanRL DDPG 0.1); noisy actions are clipped to [0, 1]."""
    max_grad_norm: float = 0.5
    """Max norm of each agent's actor and critic gradient (openai/maddpg: 0.5)."""
    critic_input: str = "observations"
    """Critic input besides all actions: 'observations' (all o_j, Lowe et al.) or 'state' (s_i)."""
    critic_dtype: str = "bfloat16"
    """Critic inputs and matmuls (online, target, and the actor step through them): 'float32'
    or 'bfloat16' (bf16 inputs and autocast products; fp32 weights, Adam and losses; AMX on
    recent CPUs: ~0.65x the fp32 epoch time, final reward inside fp32's 3-seed range, see
    docs/assumptions.md). A float64 learner (exactness checks) keeps float64 critics."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive(self, "actor_lr", "critic_lr", "reward_scale")
        check_non_negative(self, "exploration_std", "max_grad_norm")
        check_unit(self, "gamma", "tau")
        check_int(self, "buffer_capacity", "batch_size", "updates_per_epoch")
        check_int(self, "warmup_transitions", minimum=0)
        check_choice(self, "critic_input", CRITIC_INPUTS)
        check_choice(self, "critic_dtype", CRITIC_DTYPES)


def td_target(reward: Tensor, done: Tensor, next_q: Tensor, gamma: float) -> Tensor:
    """``y = r + gamma (1 - d) Q'(x', mu'(o'))`` (Lowe et al. Eq. 6).

    Args:
        reward: ``[B, N]`` rewards (in the critic's scale).
        done: ``[B, 1]`` or ``[B, N]`` (bool or float) episode ends; no bootstrap where set.
        next_q: ``[B, N]`` target critics' values at the next state and target actions.
        gamma: discount.

    Returns:
        ``[B, N]`` TD targets.
    """
    return reward + gamma * (1.0 - done.to(reward.dtype)) * next_q


@torch.no_grad()
def soft_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
    """Polyak averaging ``theta' <- tau theta + (1 - tau) theta'`` of every parameter, in place."""
    for target_param, param in zip(target.parameters(), online.parameters(), strict=True):
        target_param.mul_(1.0 - tau).add_(tau * param)


class MADDPG(CheckpointMixin):
    """Per-agent deterministic actors and centralised critics (stacked weights), off-policy.

    Args:
        spec: sizes of the game.
        config: hyperparameters.
        seed: seed of the weight initialisation and of all sampling (exploration, minibatches).
        device, dtype: where and in which precision networks and buffer live.
    """

    checkpointed = (
        "actor",
        "critic",
        "target_actor",
        "target_critic",
        "actor_optimizer",
        "critic_optimizer",
        "buffer",
    )
    """Attributes saved in checkpoints (with the sampling generator)."""

    def __init__(
        self,
        spec: EnvSpec,
        config: MADDPGConfig,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.spec, self.config = spec, config
        self.device = torch.device(device)
        n, obs_dim, act_dim = spec.num_agents, spec.obs_dim, spec.action_dim
        init = torch.Generator().manual_seed(seed)
        self.actor = StackedMLP(
            n,
            obs_dim,
            config.hidden_sizes,
            act_dim,
            output_gain=config.actor_output_gain,
            generator=init,
        )
        self.critic = StackedMLP(n, self.critic_input_dim, config.hidden_sizes, 1, generator=init)
        self.actor.to(device=self.device, dtype=dtype)
        self.critic.to(device=self.device, dtype=dtype)
        self.target_actor = copy.deepcopy(self.actor).requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr)
        fields = {
            "obs": (n, obs_dim),
            "actions": (n, act_dim),
            "reward": (n,),
            "next_obs": (n, obs_dim),
            "done": (),
        }
        if config.critic_input == "state":
            fields |= {"state": (n, spec.state_dim), "next_state": (n, spec.state_dim)}
        self.buffer = ReplayBuffer(
            config.buffer_capacity,
            fields,
            device=self.device,
            dtype=dtype,
            dtypes={"done": torch.bool},
        )
        self.generator = torch.Generator(device=self.device).manual_seed(seed + 1)
        self.generators = [self.generator]  # one run: MADDPG is not batched over runs yet
        self.rows_per_run = n
        # eye[i, j] = (i == j): agent i's critic sees its own actor's action in slot i.
        self._own_slot = torch.eye(n, dtype=torch.bool, device=self.device)[:, :, None]

    @property
    def critic_input_dim(self) -> int:
        """Input size of each critic: ``N O + N A`` (observations) or ``S + N A`` (state)."""
        spec = self.spec
        joint_actions = spec.num_agents * spec.action_dim
        if self.config.critic_input == "observations":
            return spec.num_agents * spec.obs_dim + joint_actions
        return spec.state_dim + joint_actions

    def critic_input(self, obs: Tensor, state: Tensor | None, joint_actions: Tensor) -> Tensor:
        """Each critic's input ``(x_i, a_1, ..., a_N)``.

        Args:
            obs: ``[B, N, O]`` observations.
            state: ``[B, N, S]`` global states (read only with ``critic_input="state"``).
            joint_actions: ``[B, N, N A]`` the joint action each agent's critic evaluates
                (row ``i``: ``a_1, ..., a_N`` as critic ``i`` sees them).

        Returns:
            ``[B, N, critic_input_dim]``.
        """
        batch, n, _ = obs.shape
        if self.config.critic_input == "observations":
            x = obs.reshape(batch, 1, -1).expand(batch, n, -1)  # (o_1, ..., o_N) for every i
        else:
            if state is None:
                raise ValueError("critic_input='state' needs the global state")
            x = state
        return torch.cat((x, joint_actions), dim=-1)

    def q_values(
        self, critic: StackedModule, obs: Tensor, state: Tensor | None, joint_actions: Tensor
    ) -> Tensor:
        """``[B, N]`` values ``Q_i(x_i, a_1, ..., a_N)`` of ``critic`` (arguments as in
        :meth:`critic_input`), in the learner's dtype. With ``critic_dtype="bfloat16"`` the input
        is built in bfloat16 (its concatenation and agent-major copies, most of a critic step's
        time, move half the bytes) and the matmuls run under bfloat16 autocast (float32 learners
        only)."""
        if self.config.critic_dtype == "float32" or obs.dtype != torch.float32:
            return critic(self.critic_input(obs, state, joint_actions)).squeeze(-1)
        half = torch.bfloat16
        x = self.critic_input(
            obs.to(half), None if state is None else state.to(half), joint_actions.to(half)
        )
        with torch.autocast(self.device.type, dtype=half):
            return critic(x).squeeze(-1).to(obs.dtype)

    def policy(self, obs: Tensor, actor: StackedModule | None = None) -> Tensor:
        """Deterministic actions ``mu_i(o_i) = sigmoid(MLP_i(o_i))``: ``[B, N, O] -> [B, N, A]``."""
        return torch.sigmoid((self.actor if actor is None else actor)(obs))

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Actions for ``obs [B, N, O]`` in ``[0, 1]``.

        ``deterministic``: ``mu(o)``. Otherwise uniform random actions while the buffer holds
        fewer than ``warmup_transitions``, then ``clip(mu(o) + sigma z, 0, 1)`` with
        ``z ~ N(0, 1)`` from the learner's generator. ``log_prob`` is zero (deterministic policy).
        """
        cfg = self.config
        mean = self.policy(obs)
        zeros = torch.zeros(mean.shape[:-1], dtype=mean.dtype, device=mean.device)
        if deterministic:
            return PolicyOutput(mean, zeros)
        if len(self.buffer) < cfg.warmup_transitions:
            uniform = torch.rand(
                mean.shape, generator=self.generator, dtype=mean.dtype, device=mean.device
            )
            return PolicyOutput(uniform, zeros)
        noise = torch.randn(
            mean.shape, generator=self.generator, dtype=mean.dtype, device=mean.device
        )
        return PolicyOutput((mean + cfg.exploration_std * noise).clamp(0.0, 1.0), zeros)

    # ------------------------------------------------------------------ learning
    def update(self, rollout: Rollout) -> dict[str, float]:
        """Store the rollout, then ``updates_per_epoch`` gradient steps once warm.

        Every rollout row is a finished one-slot episode (``done = 1``).

        Returns:
            ``critic_loss`` and ``actor_loss`` (means over steps and agents; NaN while warming
            up), ``q_mean`` (mean ``Q_i(x, a)`` in reward units), ``buffer_size`` and the
            timers ``timers/critic_update_s`` (sampling and critic steps) and
            ``timers/actor_update_s`` (actor steps and target updates).
        """
        cfg = self.config
        self.buffer.add(self._transitions(rollout))
        stats = {
            "critic_loss": math.nan,
            "actor_loss": math.nan,
            "q_mean": math.nan,
            "buffer_size": float(len(self.buffer)),
            "timers/critic_update_s": 0.0,
            "timers/actor_update_s": 0.0,
        }
        if len(self.buffer) < cfg.warmup_transitions:
            return stats
        critic_losses, actor_losses, q_means = [], [], []
        critic_time = actor_time = 0.0
        for _ in range(cfg.updates_per_epoch):
            tick = self._clock()
            batch = self.buffer.sample(cfg.batch_size, self.generator)
            critic_loss, q_mean = self._update_critic(batch)
            tock = self._clock()
            actor_losses.append(self._update_actor(batch))
            soft_update(self.target_critic, self.critic, cfg.tau)
            soft_update(self.target_actor, self.actor, cfg.tau)
            done = self._clock()
            critic_losses.append(critic_loss)
            q_means.append(q_mean)
            critic_time += tock - tick
            actor_time += done - tock
        stats.update(
            {
                "critic_loss": float(torch.stack(critic_losses).mean()),
                "actor_loss": float(torch.stack(actor_losses).mean()),
                "q_mean": float(torch.stack(q_means).mean()) / cfg.reward_scale,
                "timers/critic_update_s": critic_time,
                "timers/actor_update_s": actor_time,
            }
        )
        return stats

    def _transitions(self, rollout: Rollout) -> dict[str, Tensor]:
        """The buffer's fields of a batch of one-slot episodes."""
        batch = {
            "obs": rollout.obs,
            "actions": rollout.actions,
            "reward": rollout.reward,
            "next_obs": rollout.next_obs,
            "done": torch.ones(rollout.reward.shape[0], dtype=torch.bool, device=self.device),
        }
        if self.config.critic_input == "state":
            batch |= {"state": rollout.state, "next_state": rollout.next_state}
        return batch

    def _joint(self, actions: Tensor) -> Tensor:
        """``[B, N, A]`` joint action, the same for every critic: ``[B, N, N A]``."""
        batch, n, _ = actions.shape
        return actions.reshape(batch, 1, -1).expand(batch, n, -1)

    def _update_critic(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """One Adam step of every critic on ``(Q_i(x, a) - y_i)^2`` (Lowe et al. Eq. 6)."""
        cfg = self.config
        with torch.no_grad():
            reward = cfg.reward_scale * batch["reward"]
            if bool(batch["done"].all()):  # one-slot episodes: y = c r, no bootstrap to compute
                target = reward
            else:
                next_actions = self.policy(batch["next_obs"], self.target_actor)  # mu'(o')
                next_q = self.q_values(  # Q'_i(x', mu'(o')), [B, N]
                    self.target_critic,
                    batch["next_obs"],
                    batch.get("next_state"),
                    self._joint(next_actions),
                )
                target = td_target(reward, batch["done"][:, None], next_q, cfg.gamma)
        q = self.q_values(  # Q_i(x, a), [B, N]
            self.critic, batch["obs"], batch.get("state"), self._joint(batch["actions"])
        )
        per_agent = (q - target).square().mean(dim=0)  # [N]
        self.critic_optimizer.zero_grad(set_to_none=True)
        per_agent.sum().backward()  # agent i's loss reaches only critic i's rows
        clip_grad_norm_per_agent(self.critic, cfg.max_grad_norm)
        self.critic_optimizer.step()
        return per_agent.detach().mean(), q.detach().mean()

    def _update_actor(self, batch: dict[str, Tensor]) -> Tensor:
        """One Adam step of every actor on ``-Q_i(x, a_1, ..., mu_i(o_i), ..., a_N)`` (Eq. 5)."""
        obs, actions = batch["obs"], batch["actions"]
        own = self.policy(obs)  # mu_i(o_i), [B, N, A]
        # Row i (critic i): the buffer's a_j for j != i, the current mu_i(o_i) in slot i.
        joint = torch.where(self._own_slot, own[:, None], actions[:, None])  # [B, N, N, A]
        q = self.q_values(self.critic, obs, batch.get("state"), joint.flatten(2))
        per_agent = -q.mean(dim=0)  # [N]; d(-Q_i)/d theta_j = 0 for j != i
        self.actor_optimizer.zero_grad(set_to_none=True)
        per_agent.sum().backward(inputs=list(self.actor.parameters()))
        clip_grad_norm_per_agent(self.actor, self.config.max_grad_norm)
        self.actor_optimizer.step()
        return per_agent.detach().mean()

    def _clock(self) -> float:
        """Wall time after the device's queued work (timers measure work, not launches)."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        return time.perf_counter()
