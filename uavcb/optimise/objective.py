"""What a per-task reference scores: candidate formations of T fixed tasks, in one env batch.

The optimisers of :mod:`uavcb.optimise` solve each task directly (they are *references*, an
optimiser's best per task, not baselines, which are fixed policies). One task has 4N decision
variables, the action tensor ``[N, 4]`` in ``[0, 1]`` that the environment maps to ``x, y`` in
``[-L/2, L/2]``, ``z`` in ``[H_min, H_max]`` and ``I`` in ``[0, 1]``: the box and weight bounds
C1-C4 hold by construction; C5 (every pair at least d_min apart, up to the env's
:data:`~uavcb.env.features.SEPARATION_TOLERANCE_M`) is reported for every candidate. The score is
the scalarised reward the learners see (the mean over agents of the env's per-agent reward, paper
Eq. 14, d_min penalty included), in float64; under a hover position error
(``Scenario.position_error_std_m > 0``) its expectation in closed form.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import NDArray

from uavcb.env.core import ACTION_DIM, EnvConfig, Task, UVAAEnv
from uavcb.env.hover import Outcome, hover_gain, with_gain
from uavcb.physics.array import direction_to, pairwise_distances
from uavcb.scenario import Scenario

__all__ = ["Array", "BatchObjective", "DTYPE", "Evaluation", "Index"]

Array = NDArray[np.float64]
"""Float64 arrays (candidates ``[B, 4N]``, scores ``[B]``)."""
Index = NDArray[np.integer[Any]]
"""Integer index arrays (task of each candidate, evaluation counts)."""
DTYPE = torch.float64
"""Every candidate is scored, and every start built, in float64."""


class Evaluation(NamedTuple):
    """Outcome of B candidates (float64 numpy arrays)."""

    reward: Array
    """``[B]`` mean over agents of the per-agent reward (paper Eq. 14, d_min penalty included)."""
    rate_bps: Array
    """``[B]`` transmission rate to the task's BS [bit/s]."""
    total_energy_j: Array
    """``[B]`` flight energy of the swarm [J]."""
    gain: Array
    """``[B]`` linear array gain toward the BS."""
    violated_pairs: Array
    """``[B]`` pairs closer than d_min minus the separation tolerance (C5 holds iff 0)."""
    separations_m: Array
    """``[B, N (N - 1) / 2]`` distance of every pair i < j [m]."""


class BatchObjective:
    """Scores candidate actions of T fixed tasks, any number per task, in one env batch.

    Args:
        tasks: T tasks, tensors ``[T, N, 3]``, ``[T, N]``, ``[T, 3]`` (metres).
        scenario: the physical scenario; ``None`` = the paper's.
        env_config: reward and observation settings of the env; ``None`` = the default. Its
            action mode is replaced by ``absolute``: the decision variables are the formation.
        device: torch device of the env.

    Candidates are flat absolute action vectors ``[B, 4N]`` (agent-major: ``x_1, y_1, z_1,
    I_1, x_2, ...``) in ``[0, 1]`` (the target formation mapped onto the flight box, paper
    Eq. 11, whatever mode a learner acts in), each with the index of its task.
    """

    def __init__(
        self,
        tasks: Task,
        scenario: Scenario | None = None,
        env_config: EnvConfig | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.scenario = Scenario() if scenario is None else scenario
        env_config = EnvConfig() if env_config is None else env_config
        self.env_config = dataclasses.replace(env_config, action_mode="absolute")
        self.device = torch.device(device)
        self.tasks = tasks.map(lambda t: torch.as_tensor(t, dtype=DTYPE, device=self.device))
        if self.tasks.start_positions.ndim != 3:
            raise ValueError(
                "tasks must be batched: start_positions [T, N, 3], got shape "
                f"{tuple(self.tasks.start_positions.shape)}"
            )
        self.num_tasks, self.num_agents = self.tasks.start_positions.shape[:2]
        if self.num_agents != self.scenario.num_uavs:
            raise ValueError(
                f"tasks have {self.num_agents} UAVs but the scenario has num_uavs="
                f"{self.scenario.num_uavs}"
            )
        self.dimension = ACTION_DIM * self.num_agents
        self.evaluations = np.zeros(self.num_tasks, dtype=np.int64)
        """``[T]`` candidates scored so far per task."""
        self._pairs = torch.triu_indices(self.num_agents, self.num_agents, offset=1)
        self._envs: dict[int, UVAAEnv] = {}

    def _env(self, batch: int) -> UVAAEnv:
        if batch not in self._envs:
            self._envs[batch] = UVAAEnv(
                self.scenario.with_(position_error_std_m=0.0),  # nominal; then _expected
                num_envs=batch,
                device=self.device,
                dtype=DTYPE,
                config=self.env_config,
                seed=0,
            )
        return self._envs[batch]

    def __call__(self, candidates: Array, task_index: Sequence[int] | Index) -> Evaluation:
        """Fly every candidate from its task's start and score it.

        Args:
            candidates: ``[B, 4N]`` actions in ``[0, 1]``.
            task_index: ``[B]`` index in ``[0, T)`` of each candidate's task.

        Raises:
            ValueError: candidates of the wrong shape, non-finite or outside ``[0, 1]``.
        """
        candidates = np.asarray(candidates, dtype=np.float64)
        index = np.asarray(task_index, dtype=np.int64)
        if candidates.ndim != 2 or candidates.shape != (index.size, self.dimension):
            raise ValueError(
                f"candidates must have shape ({index.size}, {self.dimension}), "
                f"got {candidates.shape}"
            )
        if not (np.isfinite(candidates).all() and candidates.min() >= 0 and candidates.max() <= 1):
            raise ValueError("candidates must be finite and lie in [0, 1]")
        rows = torch.as_tensor(index, device=self.device)
        env = self._env(index.size)
        env.reset(task=self.tasks.map(lambda tensor: tensor[rows]))
        actions = torch.as_tensor(candidates, device=self.device).unflatten(
            -1, (self.num_agents, ACTION_DIM)
        )
        result = env.step(actions)
        np.add.at(self.evaluations, index, 1)
        info = result.info
        separations = pairwise_distances(info["position_m"])[:, self._pairs[0], self._pairs[1]]
        reward, rate, gain = result.reward.mean(dim=-1), info["rate_bps"], info["gain"]
        if self.scenario.position_error_std_m > 0:
            reward, rate, gain = self._expected(Outcome(reward, rate, gain), info, rows)
        return Evaluation(
            *(
                tensor.cpu().numpy()
                for tensor in (
                    reward,
                    rate,
                    info["total_energy_j"],
                    gain,
                    info["violated_pairs"],
                    separations,
                )
            )
        )

    def _expected(
        self, nominal: Outcome, info: dict[str, torch.Tensor], rows: torch.Tensor
    ) -> Outcome:
        """``[B]`` expected reward, rate and gain under the scenario's hover error
        (:func:`~uavcb.env.hover.hover_gain` ``expected``, :func:`~uavcb.env.hover.with_gain`)
        of the nominal outcome: the mean over agents of the reward, shifted once."""
        positions = info["position_m"]
        theta, phi, _ = direction_to(positions.mean(dim=-2), self.tasks.bs_position[rows])
        expected = hover_gain(positions, info["weight"], theta, phi, self.scenario, "expected")
        return with_gain(
            nominal,
            expected,
            self.env_config.reward.weights[0],
            self.num_agents,
            self.scenario.channel.bandwidth_hz,
        )
