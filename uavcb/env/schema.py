"""The outside interface of the UVAA game: spaces and the per-agent info schema.

The PettingZoo adapter (:mod:`uavcb.env.pettingzoo`) and the TorchRL env (:mod:`uavcb.env.torchrl`)
build their spaces and their ``info`` from here, so both expose the same bounds and the same keys.

Info schema (:data:`INFO_SHAPES`): every agent gets every key, at reset as at step, with the
trailing shape given there (``()`` a scalar, ``(3,)`` a point in metres). The start keys
describe the task and are filled at reset and at step; the outcome keys are NaN at reset
(nothing has been flown yet) and hold the slot's outcome after the step. Values shared by the
swarm (rate, gain, ...) are repeated for every agent. Beside the info, both adapters give each
agent its own global state of :attr:`~uavcb.env.core.EnvConfig.global_state` (agent-specific by
default, what HATRPO-UCB's critic reads) in :func:`state_box`.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from torch import Tensor

from uavcb.env import features
from uavcb.env.core import ACTION_DIM, EnvConfig, Task
from uavcb.env.safety import SAFETY_INFO

__all__ = [
    "START_SHAPES",
    "OUTCOME_SHAPES",
    "INFO_SHAPES",
    "INFO_DOCS",
    "action_box",
    "observation_box",
    "state_box",
    "agent_infos",
]

START_SHAPES: dict[str, tuple[int, ...]] = {
    "start_position_m": (3,),
    "start_weight": (),
    "bs_position_m": (3,),
}
"""The task: the agent's start position [m] and weight, the BS position [m]."""

OUTCOME_SHAPES: dict[str, tuple[int, ...]] = {
    "rate_bps": (),
    "gain": (),
    "total_energy_j": (),
    "bs_distance_m": (),
    "elevation_deg": (),
    "min_distance_m": (),
    "violated_pairs": (),
    "clipped_fraction": (),
    "reward/transmission": (),
    "energy_j": (),
    "flight_time_s": (),
    "position_m": (3,),
    "weight": (),
    "reward/height": (),
    "reward/energy": (),
    "reward/to_bs": (),
    "reward/cohesion": (),
    "reward/violations": (),
    "reward_vector": (len(features.REWARD_VECTOR),),
    "objectives": (len(features.OBJECTIVES),),
    **{key: () for key in SAFETY_INFO},
}
"""The slot's outcome (:meth:`~uavcb.env.core.UVAAEnv.step` ``info`` under the same keys, the
swarm's values repeated per agent; ``reward_vector`` is the agent's
:data:`~uavcb.env.features.REWARD_VECTOR`, ``objectives`` the swarm's rate [bit/s] and flight
energy [J])."""

INFO_SHAPES: dict[str, tuple[int, ...]] = {**START_SHAPES, **OUTCOME_SHAPES}
"""Every info key and its trailing shape per agent."""

INFO_DOCS: dict[str, str] = {
    "start_position_m": "the agent's position at the start of the slot [m]",
    "start_weight": "the agent's excitation weight at the start",
    "bs_position_m": "the target BS (x, y, 0) [m]",
    "rate_bps": "transmission rate of the swarm to the BS [bit/s] (paper Eq. 2)",
    "gain": "array gain toward the BS, linear (paper Eq. 4; under a hover error env/hover.py)",
    "total_energy_j": "flight energy of the whole swarm [J]",
    "bs_distance_m": "distance from the UVAA origin to the BS [m]",
    "elevation_deg": "elevation angle of the link [deg] (paper Eq. 1)",
    "min_distance_m": "smallest distance between two UAVs of the flown formation [m]",
    "violated_pairs": "pairs closer than d_min in the flown formation (C5)",
    "clipped_fraction": "fraction of action entries clipped to [0, 1]",
    "reward/transmission": "r_TR = G / N, shared (paper Eq. 13)",
    "energy_j": "the agent's flight energy [J] (paper Eq. 7-9)",
    "flight_time_s": "the agent's flight time [s]",
    "position_m": "the agent's flown (hover) target [m]: decided, projected onto C5 when the "
    "safety layer is on",
    "weight": "the agent's excitation weight I",
    "reward/height": "r_H = z / H_max",
    "reward/energy": "r_EC = -E / E_ref",
    "reward/to_bs": "r_U2B = -d_ir / D_U2B",
    "reward/cohesion": "r_U2U = -(sum_j d_ji + d_io) / kappa",
    "reward/violations": "number of other UAVs closer than d_min to this agent",
    "reward_vector": "the agent's reward terms as one vector (r_TR, r_H, r_EC, r_U2B, r_U2U, "
    "minus the violations; its dot product with RewardConfig.vector_weights is the reward)",
    "objectives": "the swarm's physical objectives: rate [bit/s] and flight energy [J]",
    "violated_pairs_decided": "pairs closer than d_min in the decided formation, before the "
    "safety layer",
    "safety_energy_j": "flight energy the safety layer added to the swarm's [J]",
    "safety_displacement_m": "largest move of a UAV by the safety layer [m]",
}
"""What every info key holds, with its unit (the docs' layouts page, docs/generate.py)."""


def _box(low: np.ndarray, high: np.ndarray) -> spaces.Box:
    return spaces.Box(low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32)


def action_box() -> spaces.Box:
    """One agent's action ``Box(float32, [4], 0, 1)``: (x, y, z) a target in the flight box or a
    move from the start (the env's ``action_mode``, :mod:`uavcb.env.actions`) and the
    excitation weight."""
    return _box(np.zeros(ACTION_DIM), np.ones(ACTION_DIM))


def _with_preference(
    config: EnvConfig, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds with a conditioned env's last entry, the observed preference ``log_4(s)``."""
    if not config.preference.conditioned:
        return low, high
    feature_low, feature_high = config.preference.feature_bounds()
    return np.append(low, feature_low), np.append(high, feature_high)


def observation_box(config: EnvConfig, num_agents: int) -> spaces.Box:
    """One agent's observation ``Box(float32, [O])`` (:func:`features.observation_bounds`, and
    the preference of a conditioned env last)."""
    low, high = features.observation_bounds(config.observation_kind, num_agents)
    return _box(*_with_preference(config, low.numpy(), high.numpy()))


def state_box(config: EnvConfig, num_agents: int, kind: str | None = None) -> spaces.Box:
    """One agent's global state ``Box(float32, [S])`` of ``kind`` (``None`` = the config's).

    EP (:class:`~uavcb.env.features.StateLayout`): normalised UAV x, y in [-1, 1], z and I in
    [0, 1], the reference point likewise; agent-specific adds theta / pi in [0, 1], phi / pi in
    [-1, 1] and distances / D_box in [0, 1]; FP is every agent's observation bounds; a
    conditioned env's preference last.
    """
    kind = config.global_state if kind is None else kind
    if kind == "fp":
        obs_low, obs_high = features.observation_bounds(config.observation_kind, num_agents)
        tiled = np.tile(obs_low.numpy(), num_agents), np.tile(obs_high.numpy(), num_agents)
        return _box(*_with_preference(config, *tiled))
    layout = features.StateLayout(num_agents)
    size = layout.agent_specific_size if kind == "agent_specific" else layout.environment_size
    low, high = np.zeros(size), np.ones(size)
    low[layout.uavs] = np.tile([-1.0, -1.0, 0.0, 0.0], num_agents)
    low[layout.reference] = [-1.0, -1.0, 0.0]
    if kind == "agent_specific":
        low[layout.own.start + 1] = -1.0  # phi_i / pi
    return _box(*_with_preference(config, low, high))


def agent_infos(task: Task, outcome: dict[str, Tensor] | None) -> dict[str, Tensor]:
    """The info of every agent of B tasks, ``{key: [B, N, *shape]}`` (:data:`INFO_SHAPES`).

    Args:
        task: the tasks being played (start ``[B, N, 3]``, weights ``[B, N]``, BS ``[B, 3]``).
        outcome: the core's step ``info``; ``None`` at reset (outcome keys become NaN).

    Returns:
        Tensors of the task's dtype and device; values shared by the swarm and the NaN
        placeholders are expanded (read-only) views.
    """
    batch, n = task.start_weights.shape
    nan = task.start_weights.new_full((), math.nan)
    infos = {
        "start_position_m": task.start_positions,
        "start_weight": task.start_weights,
        "bs_position_m": task.bs_position.unsqueeze(1).expand(batch, n, 3),
    }
    for key, shape in OUTCOME_SHAPES.items():
        if outcome is None:
            infos[key] = nan.expand(batch, n, *shape)
            continue
        value = outcome[key]
        shared = value.ndim == 1 + len(shape)  # [B, *shape]: one value for the swarm
        infos[key] = value.unsqueeze(1).expand(batch, n, *shape) if shared else value
    return infos
