"""MOMAland ``MOParallelEnv`` of one UVAA task: vector rewards for multi-objective MARL.

The paper's problem is bi-objective (UCBMOP, Sec. 3: maximise the rate, minimise the flight
energy) and its reward a weighted sum (Eq. 14). This adapter hands the vector to multi-objective
learners in MOMAland's conventions: :class:`MOUVAAParallelEnv` is the PettingZoo adapter
(:class:`~uavcb.env.pettingzoo.UVAAParallelEnv`: the same observations, actions, infos and
seeding) whose ``step`` returns one float64 NumPy vector per agent, in the Box of
:meth:`MOUVAAParallelEnv.reward_space`. Two vectors, every component to maximise:

* ``reward_vector="terms"`` (default): the six reward terms of the agent
  (:data:`~uavcb.env.features.REWARD_VECTOR`: r_TR, r_H, r_EC, r_U2B, r_U2U, minus the d_min
  violations). MOMAland's ``LinearizeReward`` with :meth:`MOUVAAParallelEnv.linear_weights`
  (the config's ``(w1, ..., w5, violation_penalty)``) gives back the scalar reward of Eq. 14.
* ``reward_vector="physical"``: the swarm's two objectives in SI units, shared by every agent:
  ``(R_T [bit/s], -E_total [J])`` (:data:`~uavcb.env.features.OBJECTIVES`, energy negated).

Factories as MOMAland's environments have them: :func:`parallel_env` and :func:`raw_env` give
the parallel env, :func:`env` its AEC form (MOMAland's ``mo_parallel_to_aec``). The version of
the env is the suffix of ``metadata["name"]``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from momaland.utils.conversions import mo_parallel_to_aec
from momaland.utils.env import MOAECEnv, MOParallelEnv

from uavcb.env.pettingzoo import UVAAParallelEnv

__all__ = ["REWARD_VECTORS", "MOUVAAParallelEnv", "env", "parallel_env", "raw_env"]

REWARD_VECTORS: tuple[str, ...] = ("terms", "physical")
"""The reward vectors the env can return (module docstring)."""


class MOUVAAParallelEnv(UVAAParallelEnv, MOParallelEnv):
    """One task of the UVAA game with a vector reward per agent (module docstring).

    Args:
        reward_vector: ``"terms"`` (the six reward terms, ``[6]``) or ``"physical"`` (rate
            [bit/s] and minus the swarm energy [J], ``[2]``).
        **kwargs: those of :class:`~uavcb.env.pettingzoo.UVAAParallelEnv` (scenario, config,
            seed, render_mode, device, dtype).
    """

    metadata: dict[str, Any] = {**UVAAParallelEnv.metadata, "name": "mouavcb_uvaa_v0"}

    def __init__(self, reward_vector: str = "terms", **kwargs: Any) -> None:
        if reward_vector not in REWARD_VECTORS:
            raise ValueError(
                f"reward_vector must be one of {REWARD_VECTORS}, got {reward_vector!r}"
            )
        super().__init__(**kwargs)
        self.reward_vector = reward_vector
        n = self.core.num_agents
        if reward_vector == "terms":
            # r_TR = G / N <= N (G <= N^2), r_H in [0, 1], the others <= 0, >= -(N - 1) violations.
            low = np.array([0.0, 0.0, -np.inf, -np.inf, -np.inf, -(n - 1.0)])
            high = np.array([float(n), 1.0, 0.0, 0.0, 0.0, 0.0])
        else:
            low, high = np.array([0.0, -np.inf]), np.array([np.inf, 0.0])
        self.reward_spaces = {
            agent: gymnasium.spaces.Box(low=low, high=high, dtype=np.float64)
            for agent in self.possible_agents
        }

    def reward_space(self, agent: str) -> gymnasium.spaces.Space:
        """The reward vector's ``Box(float64, [K])`` of ``agent`` (the same object at every
        call): ``K = 6`` for ``"terms"``, 2 for ``"physical"``."""
        return self.reward_spaces[agent]

    def linear_weights(self) -> dict[str, np.ndarray]:
        """Per-agent weights for MOMAland's ``LinearizeReward`` that give back the scalar reward
        (paper Eq. 14 with the config's weights and d_min penalty); ``"terms"`` only."""
        if self.reward_vector != "terms":
            raise ValueError("linear_weights() scalarises the 'terms' reward vector only")
        weights = np.array(self.core.config.reward.vector_weights, dtype=np.float64)
        return {agent: weights.copy() for agent in self.possible_agents}

    def step(  # type: ignore[override]  # MOMAland's rewards are vectors, PettingZoo's floats
        self, actions: dict[str, np.ndarray]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, np.ndarray],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Play the slot (:meth:`UVAAParallelEnv.step`); the rewards are float64 vectors."""
        obs, _, terminations, truncations, infos = super().step(actions)
        rewards = {agent: self._vector(infos[agent]) for agent in self.possible_agents}
        return obs, rewards, terminations, truncations, infos

    def _vector(self, info: dict[str, Any]) -> np.ndarray:
        if self.reward_vector == "terms":
            return np.asarray(info["reward_vector"], dtype=np.float64)
        rate, energy = np.asarray(info["objectives"], dtype=np.float64)
        return np.array([rate, -energy])


def raw_env(**kwargs: Any) -> MOUVAAParallelEnv:
    """The multi-objective UVAA game (keyword arguments of :class:`MOUVAAParallelEnv`)."""
    return MOUVAAParallelEnv(**kwargs)


def parallel_env(**kwargs: Any) -> MOUVAAParallelEnv:
    """The multi-objective UVAA game as a MOMAland ``MOParallelEnv`` (:func:`raw_env`)."""
    return raw_env(**kwargs)


def env(**kwargs: Any) -> MOAECEnv:
    """The multi-objective UVAA game in MOMAland's AEC form (agents act in turn, the slot is
    played when the last one has acted)."""
    aec: MOAECEnv = mo_parallel_to_aec(parallel_env(**kwargs))
    return aec
