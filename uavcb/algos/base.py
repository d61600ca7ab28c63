"""What every learner exchanges with the training loop, and the sizes of its networks.

Episodes are one slot long, so a rollout is one batch of B independent tasks: observations,
global states, the actions taken, their log-probabilities and the per-agent rewards.
:func:`network_sizes` counts a learner's input widths, MACs and parameters exactly (the terms of
the paper's complexity analysis, Sec. 4.2.4).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import torch
from torch import Tensor, nn

from uavcb.env.actions import ActionMap
from uavcb.env.core import Task, UVAAEnv
from uavcb.policies.stacked import StackedLinear
from uavcb.scenario import Scenario

__all__ = [
    "EnvSpec",
    "PolicyOutput",
    "Rollout",
    "Learner",
    "BatchedLearner",
    "CheckpointMixin",
    "collect_rollout",
    "update_runs",
    "network_sizes",
]


@dataclass(frozen=True)
class EnvSpec:
    """Sizes of the game a learner is built for."""

    num_agents: int
    """N agents (UAVs)."""
    obs_dim: int
    """O, length of one agent's observation."""
    state_dim: int
    """S, length of one agent's global state."""
    action_dim: int
    """A = 4: (x, y, z, I) in [0, 1] (:mod:`uavcb.env.actions`)."""
    scenario: Scenario | None = None
    """The physical scenario (for policies that plan in physical units, e.g. formations)."""
    action_map: ActionMap | None = None
    """How the env turns actions into targets (policies that plan targets invert it); ``None``
    = the paper's absolute map on ``scenario``."""


class PolicyOutput(NamedTuple):
    """Actions chosen for B tasks."""

    actions: Tensor
    """``[B, N, A]`` actions (Gaussian samples may leave [0, 1]; the env clips)."""
    log_prob: Tensor
    """``[B, N]`` log-probability of each agent's action (zeros for deterministic policies)."""


class Rollout(NamedTuple):
    """One batch of one-slot episodes."""

    obs: Tensor
    """``[B, N, O]`` local observations."""
    state: Tensor
    """``[B, N, S]`` global states."""
    actions: Tensor
    """``[B, N, A]`` actions as sampled (before the env's clipping)."""
    log_prob: Tensor
    """``[B, N]`` log-probabilities under the behaviour policy."""
    reward: Tensor
    """``[B, N]`` per-agent rewards; with one-slot episodes the return equals the reward."""
    next_obs: Tensor
    """``[B, N, O]`` observations after the slot (terminal)."""
    next_state: Tensor
    """``[B, N, S]`` global states after the slot (terminal)."""


class Learner(Protocol):
    """The interface the training loop drives."""

    def act(self, obs: Tensor, state: Tensor, deterministic: bool = False) -> PolicyOutput:
        """Actions for observations ``[B, N, O]`` (and global states ``[B, N, S]``)."""
        ...

    def update(self, rollout: Rollout) -> dict[str, float]:
        """One learning step on ``rollout``; returns named losses and statistics."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume exactly (networks, optimisers, RNG)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        ...


@runtime_checkable
class BatchedLearner(Learner, Protocol):
    """A learner of R runs at once on stacked parameters (seeds of one config).

    Its batches are run-major: rows ``r T .. r T + T - 1`` of every ``[R T, ...]`` tensor are run
    ``r``'s ``T`` tasks. :meth:`update_runs` returns each run's statistics; checkpoints are per run
    (``state_dict(run)``), in the format a learner of that run alone saves.
    """

    @property
    def n_runs(self) -> int:
        """R, the number of runs."""
        ...

    def update_runs(self, rollout: Rollout) -> list[dict[str, float]]:
        """One learning step of every run on ``rollout`` (``[R T, ...]``); one dict per run."""
        ...

    def state_dict(self, run: int = 0) -> dict[str, Any]:
        """Everything run ``run`` needs to resume exactly."""
        ...

    def load_run_state_dicts(self, states: Sequence[dict[str, Any]]) -> None:
        """Restore one :meth:`state_dict` per run."""
        ...


def update_runs(learner: Learner, rollout: Rollout) -> list[dict[str, float]]:
    """One learning step of each run of ``learner`` (one run unless it is batched)."""
    if isinstance(learner, BatchedLearner):
        return learner.update_runs(rollout)
    return [learner.update(rollout)]


def _run_rows(value: Any, run: int, rows: int) -> Any:
    """Run ``run``'s rows ``[run rows, (run + 1) rows)`` of every stacked tensor in ``value`` (a
    module's or optimiser's state): tensors with a leading dimension are cut (and copied, so a
    saved run does not carry the others' storage), scalars and plain values kept."""
    if isinstance(value, Tensor):
        return value[run * rows : (run + 1) * rows].clone() if value.dim() else value
    if isinstance(value, dict):
        return {key: _run_rows(item, run, rows) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_run_rows(item, run, rows) for item in value)
    return value


def _stacked_rows(values: Sequence[Any]) -> Any:
    """The inverse of :func:`_run_rows` over all runs: stacked tensors concatenated in run order,
    scalars and plain values taken from run 0 (the runs share them: step counts, sample
    counts, hyperparameters)."""
    first = values[0]
    if isinstance(first, Tensor):
        return torch.cat(list(values)) if first.dim() else first
    if isinstance(first, dict):
        return {key: _stacked_rows([value[key] for value in values]) for key in first}
    if isinstance(first, (list, tuple)):
        return type(first)(_stacked_rows(items) for items in zip(*values, strict=True))
    return first


class CheckpointMixin:
    """``state_dict`` / ``load_state_dict`` for learners: the state of every attribute named in
    ``checkpointed`` (modules, optimisers, normalisers) or ``run_checkpointed`` (a replay
    buffer) and of the sampling generators.

    A learner of R > 1 runs saves each run on its own (``state_dict(run)``: its rows of every
    stacked tensor, its generator), exactly as a learner of that run alone would, and loads all
    runs at once (:meth:`load_run_state_dicts`); with one run the state is saved as it is.
    """

    checkpointed: ClassVar[tuple[str, ...]]
    """Names of the attributes that have a ``state_dict`` (stacked: a run's rows are cut out)."""
    run_checkpointed: ClassVar[tuple[str, ...]] = ()
    """Names of the attributes that save and load each run's state themselves
    (``state_dict(run)``, ``load_run_state_dicts``; MADDPG's replay buffer), saved after
    :attr:`checkpointed`."""
    generators: list[torch.Generator]
    """The sampling generator of each run."""
    rows_per_run: int
    """G, the rows of every stacked parameter, buffer and optimiser state per run."""

    @property
    def n_runs(self) -> int:
        """R, the number of runs trained at once."""
        return len(self.generators)

    def state_dict(self, run: int = 0) -> dict[str, Any]:
        """Everything needed to resume run ``run`` exactly."""
        if not 0 <= run < self.n_runs:
            raise ValueError(f"run={run}: this learner trains {self.n_runs} runs")
        state = {name: getattr(self, name).state_dict() for name in self.checkpointed}
        if self.n_runs > 1:
            state = _run_rows(state, run, self.rows_per_run)
        state |= {name: getattr(self, name).state_dict(run) for name in self.run_checkpointed}
        state["generator"] = self.generators[run].get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` of a learner of one run."""
        self.load_run_state_dicts([state])

    def load_run_state_dicts(self, states: Sequence[dict[str, Any]]) -> None:
        """Restore one :meth:`state_dict` per run, in run order."""
        if len(states) != self.n_runs:
            raise ValueError(f"{len(states)} states for a learner of {self.n_runs} runs")
        for name in self.checkpointed:
            parts = [state[name] for state in states]
            getattr(self, name).load_state_dict(
                parts[0] if len(parts) == 1 else _stacked_rows(parts)
            )
        for name in self.run_checkpointed:
            getattr(self, name).load_run_state_dicts([state[name] for state in states])
        for generator, state in zip(self.generators, states, strict=True):
            generator.set_state(state["generator"])


@torch.no_grad()
def collect_rollout(
    env: UVAAEnv, learner: Learner, task: Task | None = None
) -> tuple[Rollout, dict[str, Tensor]]:
    """One batch of ``env.num_envs`` one-slot episodes: new tasks, the learner's actions, the slot.

    Args:
        task: the tasks (e.g. each run's, drawn from its own generator, run-major); ``None`` =
            drawn by ``env``.

    Returns:
        The rollout and the slot's physical outcome (:meth:`UVAAEnv.step`'s ``info``).
    """
    observation = env.reset(task=task)
    policy = learner.act(observation.obs, observation.state)
    result = env.step(policy.actions)
    rollout = Rollout(
        observation.obs,
        observation.state,
        policy.actions,
        policy.log_prob,
        result.reward,
        result.obs,
        result.state,
    )
    return rollout, result.info


def _layers(learner: Learner, name: str) -> list[StackedLinear]:
    module = getattr(learner, name, None)
    if not isinstance(module, nn.Module):
        raise ValueError(f"{type(learner).__name__} has no {name} network")
    return [layer for layer in module.modules() if isinstance(layer, StackedLinear)]


def network_sizes(learner: Learner) -> dict[str, int]:
    """Exact sizes of a learner's ``actor`` and ``critic`` (stacked or shared MLPs).

    Returns:
        ``actor_input`` / ``critic_input`` (input widths z_0), ``actor_macs`` / ``critic_macs``
        (``W = sum_i z_{i-1} z_i`` of one agent's network: MACs per sample, biases aside) and
        ``parameters`` (actor + critic, every agent's rows).
    """
    sizes: dict[str, int] = {}
    for name in ("actor", "critic"):
        layers = _layers(learner, name)
        sizes[f"{name}_input"] = int(layers[0].weight.shape[1])
        sizes[f"{name}_macs"] = sum(int(layer.weight[0].numel()) for layer in layers)
    sizes["parameters"] = sum(
        int(p.numel()) for name in ("actor", "critic") for p in getattr(learner, name).parameters()
    )
    return sizes
