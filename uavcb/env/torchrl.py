"""Native batched TorchRL env of the UVAA game: B tasks at once over the core env.

:func:`make_torchrl_env` builds a :class:`UVAATorchRLEnv`, a TorchRL ``EnvBase`` following the
conventions of TorchRL's ``VmasEnv``: ``batch_size = [B]``, batch-locked, one agent group
``"uav"`` (``group_map = {"uav": ["uav_0", ..., "uav_{N-1}"]}``), per-agent entries under the
group and ``done`` / ``terminated`` / ``truncated`` ``[B, 1]`` at the root.

Keys (``T`` = the env's dtype, float32 by default; bounds from :mod:`uavcb.env.schema`'s
Gymnasium boxes):

* ``("uav", "observation")`` ``[B, N, O]`` T, bounded: the local observations.
* ``("uav", "global_state")`` ``[B, N, S]`` T, bounded: each agent's own global state
  (``config.global_state``; agent-specific by default, what HATRPO-UCB's critic reads).
* ``("uav", "info", key)`` ``[B, N, *shape]`` T: the fixed info schema of
  :mod:`uavcb.env.schema` (NaN outcomes at reset; the physical outcome after the step).
* ``("uav", "action")`` ``[B, N, 4]`` T in [0, 1]: (x, y, z, I), a target in the flight box or
  a move from the start (``config.action_mode``, :mod:`uavcb.env.actions`).
* ``("uav", "reward")`` ``[B, N, 1]`` T: paper Eq. 14 per agent.
* ``("uav", "info", "reward_vector")`` ``[B, N, 6]`` T: the same reward as a vector for
  multi-objective learners (:data:`~uavcb.env.features.REWARD_VECTOR`; its dot product with
  ``config.reward.vector_weights`` is the reward), and ``("uav", "info", "objectives")``
  ``[B, N, 2]`` the swarm's rate [bit/s] and flight energy [J].

One episode is one slot, so every task terminates at every step (``truncated`` is always
False) and TorchRL resets all of them; a reset of only some tasks is refused with a
``ValueError``. The observation after the step belongs to the terminal state, which no learner
reads (one-step episodes): by default it is zero-filled and only the ``info`` carries the
outcome, so the env runs as fast as the core; ``terminal_observation=True`` computes the new
formation's observations and states (the step then costs about 1.4x).

Seeding: ``seed`` (or ``env.set_seed(s)``) seeds the core's ``torch.Generator``; resets draw
the next tasks of its stream. Everything lives on ``device``.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from uavcb.env import schema
from uavcb.env.core import EnvConfig, Observation, UVAAEnv
from uavcb.scenario import Scenario

__all__ = ["GROUP", "UVAATorchRLEnv", "make_torchrl_env"]

GROUP = "uav"
"""The one agent group of the env."""


class UVAATorchRLEnv(EnvBase):
    """B tasks of the UVAA game as one batched TorchRL env (module docstring for the keys).

    Args:
        core: the batched core env (its ``num_envs``, device, dtype, scenario and config).
        terminal_observation: compute the observations after the step (else zeros).
    """

    def __init__(self, core: UVAAEnv, terminal_observation: bool = False) -> None:
        super().__init__(device=core.device, batch_size=torch.Size([core.num_envs]))
        self.core = core
        self.terminal_observation = terminal_observation
        b, n = core.num_envs, core.num_agents
        self.group_map = {GROUP: [f"uav_{i}" for i in range(n)]}
        self._agents = torch.Size([b, n])

        config = core.config
        self.full_observation_spec = self._root(
            {
                GROUP: self._group(
                    {
                        "observation": self._bounded(schema.observation_box(config, n)),
                        "global_state": self._bounded(schema.state_box(config, n)),
                        "info": self._group(
                            {
                                key: self._unbounded(shape)
                                for key, shape in schema.INFO_SHAPES.items()
                            }
                        ),
                    }
                )
            }
        )
        self.full_action_spec = self._root(
            {GROUP: self._group({"action": self._bounded(schema.action_box())})}
        )
        self.full_reward_spec = self._root({GROUP: self._group({"reward": self._unbounded((1,))})})
        self.full_done_spec = self._root(
            {
                key: Categorical(n=2, shape=(b, 1), dtype=torch.bool, device=self.device)
                for key in ("done", "terminated", "truncated")
            }
        )
        zeros = torch.zeros((), dtype=core.dtype, device=self.device)
        self._terminal_zeros = Observation(
            zeros.expand(b, n, core.observation_dim), zeros.expand(b, n, core.state_dim)
        )
        self._not_done = torch.zeros(b, 1, dtype=torch.bool, device=self.device)

    def _bounded(self, box: spaces.Box) -> Bounded:
        """``[B, N, *box.shape]`` spec with the bounds of one agent's Gymnasium ``box``."""
        shape = (*self._agents, *box.shape)
        low, high = (
            torch.as_tensor(bound, dtype=self.core.dtype, device=self.device).expand(shape)
            for bound in (box.low, box.high)
        )
        return Bounded(low=low, high=high, shape=shape, dtype=self.core.dtype, device=self.device)

    def _unbounded(self, trailing: tuple[int, ...]) -> Unbounded:
        """``[B, N, *trailing]`` spec of the env's dtype."""
        shape = (*self._agents, *trailing)
        return Unbounded(shape=shape, dtype=self.core.dtype, device=self.device)

    def _group(self, specs: dict[str, TensorSpec]) -> Composite:
        return Composite(specs, shape=self._agents, device=self.device)

    def _root(self, specs: dict[str, TensorSpec]) -> Composite:
        return Composite(specs, shape=self.batch_size, device=self.device)

    @property
    def num_envs(self) -> int:
        """Number B of tasks played at once."""
        return self.core.num_envs

    @property
    def num_agents(self) -> int:
        """Number N of UAVs (agents) per task."""
        return self.core.num_agents

    def _group_td(
        self, observation: Observation, infos: dict[str, Tensor], **entries: Tensor
    ) -> TensorDict:
        """The ``"uav"`` entries, ``[B, N]``."""
        return TensorDict(
            {
                "observation": observation.obs,
                "global_state": observation.state,
                "info": TensorDict(infos, batch_size=self._agents, device=self.device),
                **entries,
            },
            batch_size=self._agents,
            device=self.device,
        )

    def _root_td(self, group: TensorDict, done: Tensor, truncated: Tensor) -> TensorDict:
        return TensorDict(
            {GROUP: group, "done": done, "terminated": done.clone(), "truncated": truncated},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: object) -> TensorDict:
        if tensordict is not None and "_reset" in tensordict.keys():
            if not bool(tensordict.get("_reset").all()):
                raise ValueError(
                    "cannot reset only some tasks: every task ends at every step, so reset all "
                    "of them (tensordict['_reset'] must be all True or absent)"
                )
        observation = self.core.reset()
        group = self._group_td(observation, schema.agent_infos(self.core.task, None))
        return self._root_td(group, self._not_done.clone(), self._not_done.clone())

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        result = self.core.step(tensordict.get((GROUP, "action")))
        group = self._group_td(
            result.observation if self.terminal_observation else self._terminal_zeros,
            schema.agent_infos(self.core.task, result.info),
            reward=result.reward.unsqueeze(-1),
        )
        return self._root_td(group, result.done.unsqueeze(-1), self._not_done.clone())

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self.core.generator.seed()
        else:
            self.core.generator.manual_seed(seed)


def make_torchrl_env(
    num_envs: int,
    *,
    seed: int | None = None,
    device: torch.device | str = "cpu",
    scenario: Scenario | None = None,
    config: EnvConfig | None = None,
    dtype: torch.dtype = torch.float32,
    terminal_observation: bool = False,
) -> UVAATorchRLEnv:
    """The UVAA game as a native batched TorchRL env of ``num_envs`` tasks.

    Args:
        num_envs: number B of tasks played at once (``batch_size = [B]``).
        seed: seed of the task generator; ``None`` = from the OS.
        device: torch device of every tensor and spec.
        scenario: physical scenario; ``None`` = the paper's (16 UAVs).
        config: observation, global state and reward; ``None`` = HATRPO-UCB's.
        dtype: floating dtype of observations, actions, rewards and infos.
        terminal_observation: compute the observations after the step instead of zeros
            (module docstring).
    """
    core = UVAAEnv(
        scenario, num_envs=num_envs, device=device, seed=seed, dtype=dtype, config=config
    )
    return UVAATorchRLEnv(core, terminal_observation=terminal_observation)
