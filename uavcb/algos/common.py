"""Pieces shared by the learners: the hyperparameters they share (:class:`NetworkConfig`,
:class:`OnPolicyConfig`), the on-policy update frame (:class:`OnPolicyLearner`), value
normalisation, the clipped value loss, per-agent gradient clipping and the critic update.

With one-slot episodes the return of agent i is its reward ``r_i``, so the value target is the
reward itself and the advantage is ``A_i = r_i - V_i(s_i)``.

An on-policy learner trains R runs at once (seeds of one config): run ``r``'s ``G`` networks are
rows ``r G .. r G + G - 1`` of the stacked actor and critic, and inside an update every tensor is
"per network", ``[M, R G, ...]`` (M samples of each of the R G networks). Each run has its own
generator and draws from it exactly what it draws alone (actions, agent orders, minibatch
orders), so a run's numbers do not depend on which runs share its batch.
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import torch
from torch import Tensor, nn

from uavcb.algos.base import CheckpointMixin, PolicyOutput, Rollout
from uavcb.policies.actor import StackedActor
from uavcb.policies.critic import StackedCritic
from uavcb.policies.heads import HEADS
from uavcb.policies.stacked import StackedModule
from uavcb.validation import (
    check_choice,
    check_non_negative,
    check_positive,
    check_widths,
    is_number,
)

__all__ = [
    "NetworkConfig",
    "OnPolicyConfig",
    "OnPolicyLearner",
    "OPTIMIZERS",
    "ValueNormalizer",
    "clipped_value_loss",
    "clip_grad_norm_per_agent",
    "normalize_per_agent",
    "one_slot_advantages",
    "make_optimizer",
    "fit_critic",
    "minibatch_orders",
    "scaled_step",
    "run_means",
    "per_run_means",
    "run_blocks",
    "column_mean",
    "to_columns",
    "to_run_major",
    "run_seeds",
    "stack_runs",
]

OPTIMIZERS: dict[str, Callable[..., torch.optim.Optimizer]] = {
    "adam": torch.optim.Adam,
    "sgd": torch.optim.SGD,
    "adagrad": torch.optim.Adagrad,
    "rmsprop": torch.optim.RMSprop,
}
"""Critic optimisers by name (paper Fig. 9a compares these four)."""


@dataclass(frozen=True, kw_only=True)
class NetworkConfig:
    """The networks every learner builds: stacked per-agent MLPs (paper Sec. 5.1)."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of actors and critics (paper: 2 x 64 ReLU; Lowe et al.: 2 x 64)."""
    actor_output_gain: float = 0.01
    """Orthogonal-init gain of the actor output layer (Table II; Yu et al.: 0.01): initial
    actions near the centre of the box, barely dependent on the input."""

    def __post_init__(self) -> None:
        check_widths(self, "hidden_sizes")
        check_positive(self, "actor_output_gain")


@dataclass(frozen=True, kw_only=True)
class OnPolicyConfig(NetworkConfig):
    """What the on-policy learners (HATRPO, MAPPO / IPPO) share: the action distribution and the
    critic's regression (HARL's and Yu et al.'s defaults agree on every value here)."""

    policy: str = "beta"
    """Action distribution: 'beta' (HATRPO-UCB) or 'gaussian' (HATRPO, MAPPO, IPPO)."""
    gaussian_init_std: float = 0.25
    """Initial standard deviation of the Gaussian policy [action units]."""
    beta_init_concentration: float | None = None
    """Initial alpha + beta of the Beta policy (> 2; larger = less initial spread around 0.5);
    None = the paper's head, 2 + 2 ln 2 (std 0.239)."""
    value_clip: float = 0.2
    """Clip parameter of the value loss (Table II; Yu et al.: 0.2)."""
    huber_delta: float = 10.0
    """Huber width of the value loss; 0 = squared error (HARL, Yu et al.: 10)."""
    max_grad_norm: float = 10.0
    """Max gradient norm of each network (a shared one as a whole; Table II, Yu et al.: 10)."""
    value_normalization: bool = True
    """Regress normalised value targets (HARL's and Yu et al.'s ValueNorm)."""
    normalize_advantages: bool = True
    """Standardise advantages over the batch (per network: pooled when shared)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(self, "policy", HEADS)
        check_positive(self, "gaussian_init_std", "max_grad_norm")
        if self.beta_init_concentration is not None and not (
            is_number(self.beta_init_concentration) and self.beta_init_concentration > 2
        ):
            raise ValueError(
                f"beta_init_concentration must be a finite number > 2 or None, got "
                f"{self.beta_init_concentration!r}"
            )
        check_non_negative(self, "value_clip", "huber_delta")


def make_optimizer(name: str, parameters: Any, lr: float) -> torch.optim.Optimizer:
    """The optimiser ``name`` (:data:`OPTIMIZERS`) over ``parameters`` with learning rate ``lr``."""
    if name not in OPTIMIZERS:
        raise ValueError(f"optimizer must be one of {sorted(OPTIMIZERS)}, got {name!r}")
    return OPTIMIZERS[name](parameters, lr=lr)


def run_blocks(x: Tensor, runs: int) -> Tensor:
    """``[M, R G, ...]`` -> ``[R, M, G, ...]``: each run's block of columns laid out in memory as
    a run alone's ``[M, G, ...]`` tensor (copied when the columns are inner to the samples), so
    that a reduction over a block sums in a run alone's order: over the R G columns at once, a
    reduction along the samples vectorises across all of them and sums in another order
    (docs/assumptions.md). R = 1: a view of ``x``."""
    blocks = x.unflatten(1, (runs, -1)).transpose(0, 1)
    return blocks.contiguous() if x.stride(0) > x.stride(1) else blocks


def to_columns(x: Tensor, runs: int) -> Tensor:
    """Run-major ``[R T, N, ...]`` -> columns ``[T, R N, ...]`` (run ``r``'s agents are columns
    ``r N .. r N + N - 1``; a view for R = 1)."""
    return x.unflatten(0, (runs, -1)).transpose(0, 1).flatten(1, 2)


def to_run_major(x: Tensor, runs: int) -> Tensor:
    """Columns ``[T, R N, ...]`` -> run-major ``[R T, N, ...]`` (the inverse of
    :func:`to_columns`)."""
    return x.unflatten(1, (runs, -1)).transpose(0, 1).flatten(0, 1)


Networks = TypeVar("Networks", bound=tuple[StackedModule, ...])
"""The stacked networks one run builds (a tuple of modules, e.g. its actor and critic)."""


def run_seeds(seed: int | Sequence[int]) -> tuple[int, ...]:
    """The run seeds of a learner's ``seed`` argument: one int (one run) or one per run.

    Raises:
        ValueError: no seed.
    """
    seeds = (seed,) if isinstance(seed, int) else tuple(seed)
    if not seeds:
        raise ValueError("seed: at least one run seed is needed")
    return seeds


def stack_runs(
    build: Callable[[int, torch.Generator], Networks], rows: int, seeds: Sequence[int]
) -> Networks:
    """Networks of R runs stacked: ``build(rows, generator)`` makes one run's networks (``rows``
    rows each) from the generator seeded by that run's seed, as a run alone; the R runs' are
    built one by one and concatenated row-wise into networks of ``R rows`` rows (run ``r``'s rows
    ``r rows .. r rows + rows - 1``). R = 1: the run's networks themselves."""
    per_run = [build(rows, torch.Generator().manual_seed(seed)) for seed in seeds]
    if len(per_run) == 1:
        return per_run[0]
    stacked = build(len(per_run) * rows, torch.Generator())
    with torch.no_grad():
        for module, parts in zip(stacked, zip(*per_run, strict=True), strict=True):
            for name, parameter in module.named_parameters():
                parameter.copy_(torch.cat([part.get_parameter(name) for part in parts]))
    return stacked


def column_mean(x: Tensor, runs: int = 1) -> Tensor:
    """Mean over the samples of ``x [M, R G, ...]``, run by run (:func:`run_blocks`):
    ``[R G, ...]``, each run's numbers those of the run alone."""
    return run_blocks(x, runs).mean(dim=1).flatten(0, 1)


class ValueNormalizer(nn.Module):
    """Per-agent running mean and variance of value targets (all targets seen so far).

    The critic regresses normalised targets ``(r - mean) / std``; values are mapped back with
    :meth:`denormalize`. Statistics merge exactly batch by batch (Chan et al.'s parallel
    variance), so they do not depend on batch boundaries.

    Args:
        n_agents: number of independent statistics (R runs' G each).
        epsilon: floor of the standard deviation.
        runs: R, the runs whose statistics these are (reduced run by run, :func:`run_blocks`).
    """

    mean: Tensor
    m2: Tensor
    count: Tensor

    def __init__(self, n_agents: int, epsilon: float = 1e-5, runs: int = 1) -> None:
        super().__init__()
        self.epsilon, self.runs = epsilon, runs
        self.register_buffer("mean", torch.zeros(n_agents, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(n_agents, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, targets: Tensor) -> None:
        """Merge a batch of targets ``[B, n_agents]`` into the statistics."""
        batch = targets.to(torch.float64)
        n_b = float(batch.shape[0])
        mean_b = column_mean(batch, self.runs)
        m2_b = run_blocks((batch - mean_b) ** 2, self.runs).sum(dim=1).flatten(0, 1)
        total = self.count + n_b
        delta = mean_b - self.mean
        self.mean += delta * n_b / total
        self.m2 += m2_b + delta.square() * self.count * n_b / total
        self.count.fill_(float(total))

    @property
    def std(self) -> Tensor:
        """``[n_agents]`` standard deviation (float64)."""
        variance = self.m2 / self.count.clamp_min(1.0)
        return variance.sqrt().clamp_min(self.epsilon)

    def normalize(self, values: Tensor) -> Tensor:
        """``(values - mean) / std`` for ``[B, n_agents]``, in the dtype of ``values``."""
        return (values - self.mean.to(values)) / self.std.to(values)

    def denormalize(self, values: Tensor) -> Tensor:
        """``values * std + mean`` for ``[B, n_agents]``."""
        return values * self.std.to(values) + self.mean.to(values)


def one_slot_advantages(
    values: Tensor,
    returns: Tensor,
    normalizer: ValueNormalizer | None,
    normalize_advantages: bool,
) -> tuple[Tensor, Tensor]:
    """Advantages ``A = r - V`` of one-slot episodes and the critic's regression targets.

    The critic's values are mapped back with the statistics it was fit on, then the statistics
    absorb this batch and the targets are normalised with them (HARL's ValueNorm order).

    Args:
        values: ``[M, G]`` critic outputs (normalised scale when ``normalizer`` is given).
        returns: ``[M, G]`` returns (= rewards: one slot per episode).
        normalizer: value statistics, or None for unnormalised values.
        normalize_advantages: standardise the advantages over the batch, per column.

    Returns:
        ``(advantages, targets)``, both ``[M, G]``.
    """
    if normalizer is None:
        baseline, targets = values, returns
    else:
        baseline = normalizer.denormalize(values)
        normalizer.update(returns)
        targets = normalizer.normalize(returns)
    advantages = returns - baseline
    runs = 1 if normalizer is None else normalizer.runs
    if normalize_advantages:
        advantages = normalize_per_agent(advantages, runs=runs)
    return advantages, targets


def normalize_per_agent(advantages: Tensor, epsilon: float = 1e-8, runs: int = 1) -> Tensor:
    """Standardise ``[B, R N]`` advantages over the batch, agent by agent (run by run,
    :func:`run_blocks`)."""
    mean = column_mean(advantages, runs).unsqueeze(0)
    if advantages.shape[0] > 1:
        std = run_blocks(advantages, runs).std(dim=1).flatten(0, 1).unsqueeze(0)
    else:
        std = torch.ones_like(mean)
    return (advantages - mean) / (std + epsilon)


def clipped_value_loss(
    values: Tensor,
    old_values: Tensor,
    targets: Tensor,
    clip: float,
    huber_delta: float | None,
    runs: int = 1,
) -> Tensor:
    """PPO-style clipped value loss (MAPPO, Yu et al. 2021), per agent.

    ``max(l(t - v), l(t - v_old - clip(v - v_old, -c, c)))`` with ``l`` the Huber loss of width
    ``huber_delta`` (or half the squared error when ``None``), averaged over the batch.

    Args:
        values: ``[B, N]`` current predictions.
        old_values: ``[B, N]`` predictions of the rollout-time critic.
        targets: ``[B, N]`` targets (same scale as the values).
        clip: value clip ``c`` (paper Table II: 0.2).
        runs: R when the N columns are R runs' (averaged run by run, :func:`column_mean`).

    Returns:
        ``[N]`` loss of each agent's critic.
    """
    clipped = old_values + (values - old_values).clamp(-clip, clip)

    def penalty(error: Tensor) -> Tensor:
        if huber_delta is None:
            return 0.5 * error.square()
        return nn.functional.huber_loss(
            error, torch.zeros_like(error), reduction="none", delta=huber_delta
        )

    return column_mean(torch.maximum(penalty(targets - values), penalty(targets - clipped)), runs)


@torch.no_grad()
def clip_grad_norm_per_agent(module: StackedModule, max_norm: float, runs: int = 1) -> Tensor:
    """Clip each agent's gradient (its rows of every stacked parameter) to ``max_norm``.

    A shared network (``n_agents == 1``) is clipped as a whole; the rows of R runs' networks
    are summed run by run (:func:`run_blocks`).

    Returns:
        ``[n_agents]`` gradient norms before clipping.
    """
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return torch.zeros(module.n_agents)
    norms = torch.stack([g.reshape(module.n_agents, -1).square().sum(dim=-1) for g in grads])
    norms = run_blocks(norms, runs).sum(dim=1).flatten(0, 1).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
    return norms


def minibatch_orders(
    generators: Sequence[torch.Generator], samples: int, device: torch.device
) -> Tensor:
    """``[samples, R]`` one random order of the ``samples`` per run, each drawn from its run's
    generator (what ``torch.randperm`` draws for a run alone)."""
    return torch.stack(
        [torch.randperm(samples, generator=g, device=g.device).to(device) for g in generators],
        dim=1,
    )


def scaled_step(
    optimizer: torch.optim.Optimizer, module: StackedModule, row_lr: Tensor | None
) -> None:
    """``optimizer.step()`` with learning rate ``row_lr [rows]`` for each row of ``module``'s
    stacked parameters (runs of different learning rates in one batch); ``None``: the plain
    step at the optimiser's own.

    Every optimiser of :data:`OPTIMIZERS` moves a parameter by the learning rate times a
    direction its state gives independently of it: the step is taken at the largest rate and
    each row's change scaled down by its own over it (no row's rounding is amplified).
    """
    if row_lr is None:
        optimizer.step()
        return
    top = float(row_lr.max())
    for group in optimizer.param_groups:
        group["lr"] = top
    before = [parameter.detach().clone() for parameter in module.parameters()]
    optimizer.step()
    with torch.no_grad():
        for parameter, old in zip(module.parameters(), before, strict=True):
            scale = (row_lr / top).view(-1, *([1] * (parameter.dim() - 1)))
            parameter.sub_(old).mul_(scale).add_(old)


def run_means(values: Tensor, n_runs: int) -> Tensor:
    """``[R]`` each run's mean of ``values [M, R G, ...]`` (per network): over its own
    ``[M, G, ...]`` block (:func:`run_blocks`), detached."""
    return torch.stack([block.mean() for block in run_blocks(values.detach(), n_runs)])


def per_run_means(values: Tensor, n_runs: int) -> list[float]:
    """Each run's mean of ``values [M, R G, ...]`` (:func:`run_means`), as floats."""
    return [float(mean) for mean in run_means(values, n_runs)]


def fit_critic(
    critic: StackedModule,
    optimizer: torch.optim.Optimizer,
    state: Tensor,
    targets: Tensor,
    *,
    epochs: int,
    minibatches: int,
    value_clip: float,
    huber_delta: float | None,
    max_grad_norm: float,
    generators: Sequence[torch.Generator],
    row_lr: Tensor | None = None,
) -> list[dict[str, float]]:
    """Regress the critic on ``targets`` with the clipped value loss, network by network.

    Each network's loss trains only its own rows of the stacked critic (a shared critic sums
    its agents'), so one optimiser step updates every network independently; each run shuffles
    its minibatches with its own generator.

    Args:
        critic: maps ``[M, R G, S]`` states to ``[M, R G]`` values.
        state: ``[M, R G, S]`` inputs, per network (M samples of each of R runs' G networks).
        targets: ``[M, R G]`` targets in the critic's (normalised) scale.
        epochs, minibatches: passes over the batch and minibatches per pass.
        generators: each run's RNG of the minibatch shuffling.
        row_lr: ``[R G]`` each network's learning rate (:func:`scaled_step`), or ``None``
            for the optimiser's.

    Returns:
        Per run: ``value_loss`` (last epoch, mean over its networks) and ``critic_grad_norm``.
    """
    with torch.no_grad():
        old_values = critic(state)
    runs = len(generators)
    batch, networks = state.shape[0], state.shape[1]
    columns = torch.arange(networks, device=state.device)
    size = math.ceil(batch / minibatches)
    losses: list[Tensor] = []
    norms: list[Tensor] = []
    for _ in range(epochs):
        order = minibatch_orders(generators, batch, state.device).repeat_interleave(
            networks // runs, dim=1
        )
        losses.clear()
        for start in range(0, batch, size):
            index = order[start : start + size]  # [m, R G]
            values = critic(state[index, columns])
            per_agent = clipped_value_loss(
                values,
                old_values[index, columns],
                targets[index, columns],
                value_clip,
                huber_delta,
                runs,
            )
            optimizer.zero_grad(set_to_none=True)
            per_agent.sum().backward()
            norms.append(
                clip_grad_norm_per_agent(critic, max_grad_norm, runs).view(runs, -1).mean(1)
            )
            scaled_step(optimizer, critic, row_lr)
            losses.append(per_agent.detach().view(runs, -1).mean(1))
    return [
        {
            "value_loss": sum(float(loss[run]) for loss in losses) / len(losses),
            "critic_grad_norm": sum(float(norm[run]) for norm in norms) / len(norms),
        }
        for run in range(runs)
    ]


class OnPolicyLearner(CheckpointMixin):
    """The frame of an on-policy update on one-slot episodes, shared by HATRPO and PPO, for R
    runs at once (R = 1: one run).

    ``update_runs``: the critic's values give the advantages ``A = r - V`` and the normalised
    targets (:func:`one_slot_advantages`), the subclass's actor step uses the advantages, then the
    critic regresses the targets (:func:`fit_critic`). A subclass builds its networks with
    ``_build``, says what its critic reads (``_critic_batch``) and steps its actor
    (``_update_actor``).

    Layouts: the env's batches are run-major ``[R T, N, ...]``; the networks read "columns"
    ``[T, R N, ...]`` (run ``r``'s agents are columns ``r N .. r N + N - 1``,
    :meth:`columns`), and the update works per network (``[M, R G, ...]``).
    """

    config: OnPolicyConfig
    seeds: tuple[int, ...]
    """The run seeds, one per run."""
    critic_epochs: int
    """Critic passes over each batch."""
    critic_minibatches: int
    """Critic minibatches per pass."""
    batched = True
    """Trains R runs at once on stacked parameters (:class:`~uavcb.algos.base.BatchedLearner`)."""
    batch_values: tuple[str, ...] = ()
    """Config fields whose value may differ between the runs of a batch
    (:meth:`set_run_values`): learning rates ``<name>_lr`` (of the optimiser
    ``<name>_optimizer``) and values the update reads by :meth:`run_value`."""

    def _build(
        self,
        n_networks: int,
        actor_inputs: int,
        critic_inputs: int,
        *,
        action_dim: int,
        critic_optimizer: str,
        critic_lr: float,
        critic_epochs: int,
        critic_minibatches: int,
        seed: int | Sequence[int],
        device: torch.device | str,
        dtype: torch.dtype,
    ) -> None:
        """Stacked actor and critic of ``n_networks`` rows per run, value statistics, critic
        optimiser and schedule, and each run's sampling generator (seeded ``seed + 1``; the
        weights from ``seed``, as a run alone: the runs' networks are built one by one and
        stacked)."""
        cfg = self.config
        self.seeds = run_seeds(seed)
        runs = len(self.seeds)
        self.rows_per_run = n_networks
        self.critic_epochs, self.critic_minibatches = critic_epochs, critic_minibatches
        self.device = torch.device(device)
        head_options = (
            {"init_std": cfg.gaussian_init_std}
            if cfg.policy == "gaussian"
            else {"init_concentration": cfg.beta_init_concentration}
        )

        def networks(rows: int, init: torch.Generator) -> tuple[StackedActor, StackedCritic]:
            actor = StackedActor(
                rows,
                actor_inputs,
                action_dim,
                cfg.policy,
                cfg.hidden_sizes,
                cfg.actor_output_gain,
                head_options=head_options,
                generator=init,
            )
            return actor, StackedCritic(rows, critic_inputs, cfg.hidden_sizes, generator=init)

        self.actor, self.critic = stack_runs(networks, n_networks, self.seeds)
        self.actor.to(device=self.device, dtype=dtype)
        self.critic.to(device=self.device, dtype=dtype)
        self.value_normalizer = ValueNormalizer(runs * n_networks, runs=runs).to(self.device)
        self.critic_optimizer = make_optimizer(
            critic_optimizer, self.critic.parameters(), critic_lr
        )
        self.generators = [
            torch.Generator(device=self.device).manual_seed(s + 1) for s in self.seeds
        ]
        self.run_values: dict[str, Tensor] = {}
        """``[R]`` float64 per-run values of :attr:`batch_values` fields (:meth:`run_value`)."""
        self.row_lrs: dict[str, Tensor] = {}
        """``[R G]`` each row's learning rate, per ``<name>_lr`` field given per run."""

    def set_run_values(self, values: Mapping[str, Sequence[float]]) -> None:
        """Run ``r`` takes ``values[name][r]`` for the config field ``name`` (one of
        :attr:`batch_values`) instead of the config's: a learning rate is its rows' in the
        optimiser's steps (:func:`scaled_step`), another value is read per run by the update
        (:meth:`run_value`).

        Raises:
            ValueError: a field that is not in :attr:`batch_values`, or not one value per run.
        """
        unknown = sorted(set(values) - set(self.batch_values))
        if unknown:
            raise ValueError(
                f"{type(self).__name__} takes per-run values of {list(self.batch_values)}, "
                f"not {unknown}"
            )
        for name, per_run in values.items():
            if len(per_run) != self.n_runs:
                raise ValueError(f"{name}: {len(per_run)} values for {self.n_runs} runs")
            self.run_values[name] = torch.tensor(per_run, dtype=torch.float64, device=self.device)
            if name.endswith("_lr"):
                self.row_lrs[name] = self._per_row(self.run_values[name])

    def run_value(self, name: str) -> float | Tensor:
        """The config field ``name``: its ``[R]`` float64 per-run values where
        :meth:`set_run_values` gave them, else the config's value (every run's)."""
        return self.run_values.get(name, getattr(self.config, name))

    def row_value(self, name: str) -> float | Tensor:
        """The config field ``name`` per row of the stacked networks: ``[R G]`` (each run's value
        on its G rows, in the networks' dtype) where :meth:`set_run_values` gave it per run,
        else the config's value (every row's)."""
        run = self.run_values.get(name)
        return getattr(self.config, name) if run is None else self._per_row(run)

    def _per_row(self, run: Tensor) -> Tensor:
        """``[R]`` per-run values -> ``[R G]`` per row, in the networks' dtype."""
        return run.repeat_interleave(self.rows_per_run).to(next(self.actor.parameters()).dtype)

    def state_dict(self, run: int = 0) -> dict[str, Any]:
        """:meth:`CheckpointMixin.state_dict` with the run's own learning rates in its
        optimisers' state (what a learner of that run alone saves)."""
        state = super().state_dict(run)
        for name in self.row_lrs:
            optimizer = state[name.removesuffix("_lr") + "_optimizer"]
            lr = float(self.run_values[name][run])
            optimizer["param_groups"] = [{**group, "lr": lr} for group in optimizer["param_groups"]]
        return state

    def columns(self, x: Tensor) -> Tensor:
        """Run-major ``[R T, N, ...]`` -> columns ``[T, R N, ...]`` (:func:`to_columns`)."""
        return to_columns(x, self.n_runs)

    def rows(self, x: Tensor) -> Tensor:
        """Columns ``[T, R N, ...]`` -> run-major ``[R T, N, ...]`` (:func:`to_run_major`)."""
        return to_run_major(x, self.n_runs)

    def actor_input(self, obs: Tensor) -> Tensor:
        """What the actor reads for observation columns ``obs [T, R N, O]`` (the
        observations)."""
        return obs

    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Sample (or take the mean of) each agent's policy at ``obs [R T, N, O]``; run ``r``
        samples its ``T`` tasks with its own generator."""
        inputs = self.actor_input(self.columns(obs))
        if deterministic:
            actions = self.rows(self.actor.deterministic(inputs))
            return PolicyOutput(
                actions, torch.zeros(actions.shape[:-1], dtype=actions.dtype, device=actions.device)
            )
        params = self.actor(inputs)  # [T, R N, A, 2]
        head, agents = self.actor.head, obs.shape[1]
        drawn = []
        for run, generator in enumerate(self.generators):
            run_params = params[:, run * agents : (run + 1) * agents]
            actions = head.sample(run_params, generator)
            drawn.append((actions, head.log_prob(run_params, actions)))
        actions, log_prob = (
            parts[0] if len(parts) == 1 else torch.cat(parts) for parts in zip(*drawn, strict=True)
        )
        return PolicyOutput(actions, log_prob)

    @abstractmethod
    def _critic_batch(self, rollout: Rollout) -> tuple[Tensor, Tensor]:
        """The critic's inputs ``[M, R G, D]`` and the returns ``[M, R G]`` it regresses."""

    @abstractmethod
    def _update_actor(self, rollout: Rollout, advantages: Tensor) -> list[dict[str, float]]:
        """The actor step on ``advantages [M, R G]``; returns named statistics per run."""

    def update(self, rollout: Rollout) -> dict[str, float]:
        """One iteration of a learner of one run (:meth:`update_runs`)."""
        if self.n_runs != 1:
            raise ValueError(f"update: this learner trains {self.n_runs} runs; use update_runs")
        return self.update_runs(rollout)[0]

    def update_runs(self, rollout: Rollout) -> list[dict[str, float]]:
        """One iteration of every run: values -> advantages -> actor step -> critic epochs.

        Args:
            rollout: run-major ``[R T, N, ...]``.

        Returns:
            Per run, the actor's and the critic's statistics and the timers
            ``timers/actor_update_s``, ``timers/critic_update_s`` (of the whole batch).
        """
        cfg = self.config
        tick = time.perf_counter()
        value_input, returns = self._critic_batch(rollout)  # one slot: return = reward
        with torch.no_grad():
            advantages, targets = one_slot_advantages(
                self.critic(value_input),
                returns,
                self.value_normalizer if cfg.value_normalization else None,
                cfg.normalize_advantages,
            )
        actor_stats = self._update_actor(rollout, advantages)
        tock = time.perf_counter()
        critic_stats = fit_critic(
            self.critic,
            self.critic_optimizer,
            value_input,
            targets,
            epochs=self.critic_epochs,
            minibatches=self.critic_minibatches,
            value_clip=cfg.value_clip,
            huber_delta=cfg.huber_delta or None,
            max_grad_norm=cfg.max_grad_norm,
            generators=self.generators,
            row_lr=self.row_lrs.get("critic_lr"),
        )
        done = time.perf_counter()
        return [
            {
                **actor,
                **critic,
                "timers/actor_update_s": tock - tick,
                "timers/critic_update_s": done - tock,
            }
            for actor, critic in zip(actor_stats, critic_stats, strict=True)
        ]
