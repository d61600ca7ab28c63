"""Multi-BS missions: a seeded start, then one leg per BS, each leg starting where the last ended.

The paper's evaluation (Table III) is a two-BS mission: the swarm beamforms to a far BS 1, then
flies from that formation to serve a nearer BS 2. The preset :data:`PAPER_MISSION` places the two
BSs where the LAA baseline reproduces the paper's LAA rates (1.020e6 and 1.793e7 bit/s); it was
produced by :func:`uavcb.baselines.calibration.calibrate_mission` (``docs/assumptions.md``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from uavcb.env.core import Observation, Task, UVAAEnv

__all__ = ["Mission", "PAPER_MISSION", "MISSIONS", "run_mission"]


@dataclass(frozen=True, kw_only=True)
class Mission:
    """A seeded start formation and a sequence of ground BSs."""

    name: str
    """Preset name."""
    start_seed: int
    """Seed of the start positions (uniform in the flight box, d_min respected)."""
    bs_positions_m: tuple[tuple[float, float, float], ...]
    """BS positions (x, y, 0) [m], one leg each, in order."""
    start_weight: float = 1.0
    """Excitation weight of every UAV at the start."""

    def __post_init__(self) -> None:
        if not self.bs_positions_m:
            raise ValueError("bs_positions_m must list at least one BS")
        for bs in self.bs_positions_m:
            if len(bs) != 3:
                raise ValueError(f"bs_positions_m entries must be (x, y, z), got {bs!r}")
        if not 0.0 <= self.start_weight <= 1.0:
            raise ValueError(f"start_weight must be in [0, 1], got {self.start_weight!r}")

    def start(self, env: UVAAEnv) -> tuple[Tensor, Tensor]:
        """``([N, 3], [N])`` start positions [m] and weights for ``env``'s scenario."""
        # Sampled in float64 on the CPU whatever env's dtype and device, so that every
        # evaluation of the mission starts from the same formation.
        sampler = UVAAEnv(env.scenario, seed=self.start_seed, dtype=torch.float64)
        positions = sampler.sample_positions(1)[0].to(dtype=env.dtype, device=env.device)
        return positions, torch.full_like(positions[:, 0], self.start_weight)

    def bs_tensor(self, env: UVAAEnv) -> Tensor:
        """``[K, 3]`` BS positions [m] in ``env``'s dtype and device."""
        return torch.tensor(self.bs_positions_m, dtype=env.dtype, device=env.device)


def run_mission(
    env: UVAAEnv, act: Callable[[Observation], Tensor], mission: Mission
) -> list[dict[str, Tensor]]:
    """Fly ``mission`` in every one of ``env``'s B tasks with the policy ``act``.

    Args:
        env: the environment (all B tasks start from the mission's start).
        act: maps an :class:`Observation` ``([B, N, O], [B, N, S])`` to actions ``[B, N, 4]``.
        mission: the mission.

    Returns:
        One ``info`` dict per leg (see :meth:`UVAAEnv.step`).
    """
    positions, weights = mission.start(env)
    legs = mission.bs_tensor(env)
    observation = env.reset(task=Task(positions, weights, legs[0]))
    infos = []
    for leg, bs in enumerate(legs):
        if leg > 0:
            observation = env.next_leg(bs.expand(env.num_envs, 3))
        infos.append(env.step(act(observation)).info)
    return infos


PAPER_MISSION = Mission(
    name="paper-two-bs",
    start_seed=2024,
    # calibrate_mission(): BS 1 at 9316.7 m (azimuth pi/4), BS 2 at 1604.2 m (azimuth -3 pi/4).
    bs_positions_m=((6587.92, 6587.92, 0.0), (-1134.351, -1134.351, 0.0)),
)
"""The paper's two-BS evaluation mission (Table III), calibrated on the LAA rates."""

MISSIONS: dict[str, Mission] = {PAPER_MISSION.name: PAPER_MISSION}
"""Named mission presets."""
