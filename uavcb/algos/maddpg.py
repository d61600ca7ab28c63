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
loss reaches only its own rows. In the actor step critic ``i``'s input differs from the
buffer's joint transition only in agent ``i``'s action, so its first layer is the buffer input's
product (no gradient) plus the product of that one slot's rows with ``mu_i(o_i) - a_i``:
``W_i x_i = W_i x + W_i[slot i] (mu_i(o_i) - a_i)``, the same values in real arithmetic as
building ``x_i`` (docs/assumptions.md). R runs (seeds) train at once the same way: run ``r``'s
agents are rows ``r N .. r N + N - 1`` of every network, its critics see its own agents only,
and each run samples its exploration noise and minibatches from its own generator, so its
numbers are those it gets alone (to float rounding, docs/assumptions.md).
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import torch
from torch import Tensor

from uavcb.algos.base import CheckpointMixin, EnvSpec, PolicyOutput, Rollout
from uavcb.algos.common import (
    NetworkConfig,
    clip_grad_norm_per_agent,
    column_mean,
    run_means,
    run_seeds,
    stack_runs,
    to_columns,
    to_run_major,
)
from uavcb.algos.replay import ReplayBuffer
from uavcb.policies.stacked import StackedLinear, StackedMLP, StackedModule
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
    critic_dtype: str = "float32"
    """Critic inputs and matmuls (online, target, and the actor step through them): 'float32'
    or 'bfloat16' (bf16 inputs and autocast products; fp32 weights, Adam and losses): on a CPU
    with native bf16 (AVX-512 BF16 / AMX) ~0.65x the fp32 epoch time, on one without (AVX2)
    ~7x it, the final reward inside fp32's 3-seed range either way (docs/assumptions.md). A
    float64 learner (exactness checks) keeps float64 critics."""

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
    """Per-agent deterministic actors and centralised critics (stacked weights), off-policy, for
    R runs at once (R = 1: one run).

    Run ``r``'s agents are rows ``r N .. r N + N - 1`` of the stacked actors, critics and
    targets; critic ``r N + i`` reads run ``r``'s observations (or agent ``i``'s state) and
    run ``r``'s joint action only. One replay buffer holds every run's transitions side by side
    (:class:`~uavcb.algos.replay.ReplayBuffer` with ``runs=R``); each run draws its exploration
    noise and its minibatch indices from its own generator, exactly what it draws alone, and its
    losses, gradient norms and statistics reduce over its own block
    (:func:`~uavcb.algos.common.run_blocks`).

    Layouts: the env's batches are run-major ``[R T, N, ...]``; the networks read "columns"
    ``[B, R N, ...]`` (:func:`~uavcb.algos.common.to_columns`), and a minibatch from the buffer
    is ``[B, R, N, ...]``, i.e. columns once the run and agent axes are merged.

    Args:
        spec: sizes of the game.
        config: hyperparameters.
        seed: seed of the weight initialisation (``seed``) and of all sampling (``seed + 1``:
            exploration, minibatches), or one per run to train R runs at once.
        device, dtype: where and in which precision networks and buffer live.
    """

    checkpointed = (
        "actor",
        "critic",
        "target_actor",
        "target_critic",
        "actor_optimizer",
        "critic_optimizer",
    )
    """Stacked attributes saved in checkpoints (a run's rows; with the buffer and the sampling
    generator)."""
    run_checkpointed = ("buffer",)
    """The replay buffer saves each run's transitions itself."""
    batched = True
    """Trains R runs at once on stacked parameters (:class:`~uavcb.algos.base.BatchedLearner`)."""

    def __init__(
        self,
        spec: EnvSpec,
        config: MADDPGConfig,
        seed: int | Sequence[int] = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.spec, self.config = spec, config
        self.device = torch.device(device)
        self.seeds = run_seeds(seed)
        """The run seeds, one per run."""
        n, obs_dim, act_dim = spec.num_agents, spec.obs_dim, spec.action_dim

        def networks(rows: int, init: torch.Generator) -> tuple[StackedMLP, StackedMLP]:
            actor = StackedMLP(
                rows,
                obs_dim,
                config.hidden_sizes,
                act_dim,
                output_gain=config.actor_output_gain,
                generator=init,
            )
            critic = StackedMLP(rows, self.critic_input_dim, config.hidden_sizes, 1, generator=init)
            return actor, critic

        self.actor, self.critic = stack_runs(networks, n, self.seeds)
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
            runs=len(self.seeds),
            device=self.device,
            dtype=dtype,
            dtypes={"done": torch.bool},
        )
        self.generators = [
            torch.Generator(device=self.device).manual_seed(s + 1) for s in self.seeds
        ]
        self.rows_per_run = n
        # Critic row r N + i's input columns of agent i's action (its own slot of the joint
        # action, the last N A inputs): [R N, A], with the rows [R N, 1] that index them.
        slot = self.critic_input_dim - n * act_dim + torch.arange(n, device=self.device) * act_dim
        own = slot[:, None] + torch.arange(act_dim, device=self.device)
        self._own_columns = own.repeat(self.n_runs, 1)
        self._critic_rows = torch.arange(self.n_runs * n, device=self.device)[:, None]

    @property
    def critic_input_dim(self) -> int:
        """Input size of each critic: ``N O + N A`` (observations) or ``S + N A`` (state)."""
        spec = self.spec
        joint_actions = spec.num_agents * spec.action_dim
        if self.config.critic_input == "observations":
            return spec.num_agents * spec.obs_dim + joint_actions
        return spec.state_dim + joint_actions

    def _per_run(self, x: Tensor) -> Tensor:
        """Columns ``[B, R N, ...]`` -> ``[B, R, N, ...]``."""
        return x.unflatten(1, (self.n_runs, self.spec.num_agents))

    def _broadcast(self, x: Tensor) -> Tensor:
        """Each run's ``[B, R N, F]`` columns joined, ``(x_{r1}, ..., x_{rN})``, for every agent
        of that run: ``[B, R, N, N F]``, an expanded view (run ``r``'s agents see run ``r``'s
        columns only; nothing is copied until the critic input is concatenated)."""
        per_run = self._per_run(x).flatten(2)  # [B, R, N F]
        return per_run[:, :, None].expand(-1, -1, self.spec.num_agents, -1)

    def critic_input(self, obs: Tensor, state: Tensor | None, joint_actions: Tensor) -> Tensor:
        """Each critic's input ``(x_i, a_1, ..., a_N)``, of its own run.

        Args:
            obs: ``[B, R N, O]`` observation columns.
            state: ``[B, R N, S]`` global states (read only with ``critic_input="state"``).
            joint_actions: ``[B, R, N, N A]`` the joint action each agent's critic evaluates
                (``[:, r, i]``: ``a_1, ..., a_N`` of run ``r`` as its critic ``i`` sees them).

        Returns:
            ``[B, R N, critic_input_dim]`` (one concatenation, the only copy).
        """
        if self.config.critic_input == "observations":
            x = self._broadcast(obs)  # (o_1, ..., o_N) of its run for every agent
        else:
            if state is None:
                raise ValueError("critic_input='state' needs the global state")
            x = self._per_run(state)
        return torch.cat((x, joint_actions), dim=-1).flatten(1, 2)

    def _bf16(self, obs: Tensor) -> bool:
        """Whether the critics run in bfloat16 (``critic_dtype``; float32 learners only)."""
        return self.config.critic_dtype == "bfloat16" and obs.dtype == torch.float32

    def _precision(self, obs: Tensor) -> contextlib.AbstractContextManager:
        """bfloat16 autocast for the critics' matmuls where :meth:`_bf16`, else nothing."""
        if self._bf16(obs):
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _critic_x(self, obs: Tensor, state: Tensor | None, joint_actions: Tensor) -> Tensor:
        """:meth:`critic_input`, built in bfloat16 where :meth:`_bf16` (its concatenation and
        agent-major copies, most of a critic step's time, then move half the bytes)."""
        if not self._bf16(obs):
            return self.critic_input(obs, state, joint_actions)
        half = torch.bfloat16
        return self.critic_input(
            obs.to(half), None if state is None else state.to(half), joint_actions.to(half)
        )

    def q_values(
        self, critic: StackedModule, obs: Tensor, state: Tensor | None, joint_actions: Tensor
    ) -> Tensor:
        """``[B, R N]`` values ``Q_i(x_i, a_1, ..., a_N)`` of ``critic`` (arguments as in
        :meth:`critic_input`), in the learner's dtype. With ``critic_dtype="bfloat16"`` the input
        is built in bfloat16 and the matmuls run under bfloat16 autocast (float32 learners
        only)."""
        x = self._critic_x(obs, state, joint_actions)
        with self._precision(obs):
            return critic(x).squeeze(-1).to(obs.dtype)

    def policy(self, obs: Tensor, actor: StackedModule | None = None) -> Tensor:
        """Deterministic actions ``mu_i(o_i) = sigmoid(MLP_i(o_i))``:
        ``[B, R N, O] -> [B, R N, A]`` (columns)."""
        return torch.sigmoid((self.actor if actor is None else actor)(obs))

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Actions for run-major ``obs [R T, N, O]`` in ``[0, 1]``.

        ``deterministic``: ``mu(o)``. Otherwise uniform random actions while the buffer holds
        fewer than ``warmup_transitions``, then ``clip(mu(o) + sigma z, 0, 1)`` with
        ``z ~ N(0, 1)``; run ``r`` draws its ``[T, N, A]`` from its own generator. ``log_prob``
        is zero (deterministic policy).
        """
        cfg = self.config
        mean = to_run_major(self.policy(to_columns(obs, self.n_runs)), self.n_runs)
        zeros = torch.zeros(mean.shape[:-1], dtype=mean.dtype, device=mean.device)
        if deterministic:
            return PolicyOutput(mean, zeros)
        draw = torch.rand if len(self.buffer) < cfg.warmup_transitions else torch.randn
        shape = (mean.shape[0] // self.n_runs, *mean.shape[1:])
        drawn = torch.cat(
            [
                draw(shape, generator=g, dtype=mean.dtype, device=mean.device)
                for g in self.generators
            ]
        )
        if draw is torch.rand:
            return PolicyOutput(drawn, zeros)
        return PolicyOutput((mean + cfg.exploration_std * drawn).clamp(0.0, 1.0), zeros)

    # ------------------------------------------------------------------ learning
    def update(self, rollout: Rollout) -> dict[str, float]:
        """One iteration of a learner of one run (:meth:`update_runs`)."""
        if self.n_runs != 1:
            raise ValueError(f"update: this learner trains {self.n_runs} runs; use update_runs")
        return self.update_runs(rollout)[0]

    def update_runs(self, rollout: Rollout) -> list[dict[str, float]]:
        """Store the rollout (run-major ``[R T, ...]``), then ``updates_per_epoch`` gradient
        steps of every run once warm.

        Every rollout row is a finished one-slot episode (``done = 1``).

        Returns:
            Per run: ``critic_loss`` and ``actor_loss`` (means over steps and agents; NaN while
            warming up), ``q_mean`` (mean ``Q_i(x, a)`` in reward units), ``buffer_size``
            (transitions of the run) and the timers (of the whole batch)
            ``timers/critic_update_s`` (sampling and critic steps) and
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
            return [dict(stats) for _ in range(self.n_runs)]
        critic_losses, actor_losses, q_means = [], [], []  # [R] each
        critic_time = actor_time = 0.0
        for _ in range(cfg.updates_per_epoch):
            tick = self._clock()
            batch = self._sample()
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
        critic, actor, q = (torch.stack(v) for v in (critic_losses, actor_losses, q_means))
        stats |= {"timers/critic_update_s": critic_time, "timers/actor_update_s": actor_time}
        return [
            stats
            | {
                "critic_loss": float(critic[:, run].mean()),
                "actor_loss": float(actor[:, run].mean()),
                "q_mean": float(q[:, run].mean()) / cfg.reward_scale,
            }
            for run in range(self.n_runs)
        ]

    def _transitions(self, rollout: Rollout) -> dict[str, Tensor]:
        """The buffer's fields of a batch of one-slot episodes (run-major ``[R T, ...]``)."""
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

    def _sample(self) -> dict[str, Tensor]:
        """A minibatch of ``batch_size`` transitions of every run, each run's drawn from its own
        generator, as columns: ``obs [B, R N, O]``, ``reward [B, R N]``, ``done [B, R N]``,
        ..."""
        batch = self.buffer.sample(self.config.batch_size, self.generators)  # [B, R, ...]
        done = batch.pop("done")[:, :, None].expand(-1, -1, self.spec.num_agents)
        return {name: value.flatten(1, 2) for name, value in batch.items()} | {
            "done": done.flatten(1, 2)
        }

    def _joint(self, actions: Tensor) -> Tensor:
        """``[B, R N, A]`` actions -> each run's joint action, the same for every critic of the
        run: ``[B, R, N, N A]`` (an expanded view)."""
        return self._broadcast(actions)

    def _update_critic(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """One Adam step of every critic on ``(Q_i(x, a) - y_i)^2`` (Lowe et al. Eq. 6).

        Args:
            batch: the minibatch as columns (:meth:`_sample`).

        Returns:
            ``[R]`` each run's critic loss (mean over its agents) and mean ``Q``.
        """
        cfg = self.config
        runs = self.n_runs
        with torch.no_grad():
            reward = cfg.reward_scale * batch["reward"]
            if bool(batch["done"].all()):  # one-slot episodes: y = c r, no bootstrap to compute
                target = reward
            else:
                next_actions = self.policy(batch["next_obs"], self.target_actor)  # mu'(o')
                next_q = self.q_values(  # Q'_i(x', mu'(o')), [B, R N]
                    self.target_critic,
                    batch["next_obs"],
                    batch.get("next_state"),
                    self._joint(next_actions),
                )
                target = td_target(reward, batch["done"], next_q, cfg.gamma)
        q = self.q_values(  # Q_i(x, a), [B, R N]
            self.critic, batch["obs"], batch.get("state"), self._joint(batch["actions"])
        )
        per_agent = column_mean((q - target).square(), runs)  # [R N]
        self.critic_optimizer.zero_grad(set_to_none=True)
        per_agent.sum().backward()  # agent i's loss reaches only critic i's rows
        clip_grad_norm_per_agent(self.critic, cfg.max_grad_norm, runs)
        self.critic_optimizer.step()
        return run_means(per_agent[None], runs), run_means(q, runs)

    def _update_actor(self, batch: dict[str, Tensor]) -> Tensor:
        """One Adam step of every actor on ``-Q_i(x, a_1, ..., mu_i(o_i), ..., a_N)`` (Eq. 5).

        Args:
            batch: the minibatch as columns (:meth:`_sample`): ``obs [B, R N, O]``,
                ``actions [B, R N, A]``.

        Returns:
            ``[R]`` each run's actor loss (mean over its agents).
        """
        obs, actions = batch["obs"], batch["actions"]
        runs, critic = self.n_runs, self.critic
        first = cast(StackedLinear, critic.layers[0])
        with torch.no_grad():  # W_i x + b_i at the buffer's joint action a: [R N, B, H]
            x = self._critic_x(obs, batch.get("state"), self._joint(actions))
            with self._precision(obs):
                base = critic.first_affine(x)
            # W_i[slot i]: critic i's rows of agent i's action inputs, [R N, A, H]
            own_weight = first.weight[self._critic_rows, self._own_columns]
        change = (self.policy(obs) - actions).transpose(0, 1)  # mu_i(o_i) - a_i, [R N, B, A]
        with self._precision(obs):
            # Row i (critic i of run r): run r's buffer a_j for j != i, mu_i(o_i) in slot i.
            hidden = base + torch.bmm(change.to(base.dtype), own_weight.to(base.dtype))
            q = critic.after_first(hidden, *obs.shape[:2]).squeeze(-1).to(obs.dtype)
        per_agent = -column_mean(q, runs)  # [R N]; d(-Q_i)/d theta_j = 0 for j != i
        self.actor_optimizer.zero_grad(set_to_none=True)
        per_agent.sum().backward(inputs=list(self.actor.parameters()))
        clip_grad_norm_per_agent(self.actor, self.config.max_grad_norm, runs)
        self.actor_optimizer.step()
        return run_means(per_agent[None], runs)

    def _clock(self) -> float:
        """Wall time after the device's queued work (timers measure work, not launches)."""
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        return time.perf_counter()
