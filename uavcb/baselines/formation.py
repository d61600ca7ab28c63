"""LAA and RAA as policies of the learners' interface (paper Sec. 5.1 baselines).

The swarm flies to a fixed geometric formation centred in the flight box, uniformly excited,
each UAV taking the slot that minimises the total flight energy (Hungarian assignment). A swarm
already in formation stays where it is (zero energy): the paper's "/" for the second BS.

The policy reads the UAVs' current positions from the global state, whose first 4N entries are
every UAV's normalised (x, y, z, I) for the ``ep`` and ``agent_specific`` kinds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from uavcb.algos.base import EnvSpec, PolicyOutput, Rollout
from uavcb.baselines.geometric import FORMATIONS, assign_slots
from uavcb.env.features import StateLayout
from uavcb.scenario import Scenario

__all__ = ["FormationConfig", "FormationPolicy"]


@dataclass(frozen=True, kw_only=True)
class FormationConfig:
    """A geometric baseline."""

    formation: str = "laa"
    """'laa' (linear along x) or 'raa' (most square planar grid; 4 x 4 for N = 16)."""
    spacing_m: float | None = None
    """Element spacing [m]; None = d_min (multiples of lambda allowed, >= d_min)."""
    altitude_m: float | None = None
    """Formation altitude [m]; None = (H_min + H_max) / 2."""

    def __post_init__(self) -> None:
        if self.formation not in FORMATIONS:
            raise ValueError(
                f"formation must be one of {sorted(FORMATIONS)}, got {self.formation!r}"
            )


class FormationPolicy:
    """Fly to a geometric formation, slots assigned by minimum energy; nothing to learn.

    Args:
        spec: sizes of the game; ``spec.scenario`` must be set.
        config: which formation.
        seed: unused (the policy is deterministic); kept for the common constructor.
        device, dtype: of the returned actions.
    """

    def __init__(
        self,
        spec: EnvSpec,
        config: FormationConfig,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if spec.scenario is None:
            raise ValueError("a formation policy needs the scenario (EnvSpec.scenario)")
        scenario: Scenario = spec.scenario
        self.config, self.scenario = config, scenario
        self.layout = StateLayout(spec.num_agents)
        expected = (self.layout.environment_size, self.layout.agent_specific_size)
        if spec.state_dim not in expected:
            raise ValueError(
                "formation baselines read positions from the 'ep' or 'agent_specific' global "
                f"state (size {expected[0]} or {expected[1]}), got state size {spec.state_dim}"
            )
        self.device, self.dtype = torch.device(device), dtype
        options = {"spacing_m": config.spacing_m, "altitude_m": config.altitude_m}
        self.slots = FORMATIONS[config.formation](scenario, dtype=torch.float64, **options)
        self.low = torch.tensor(scenario.box_low, dtype=torch.float64)
        self.span = torch.tensor(scenario.box_high, dtype=torch.float64) - self.low
        self.flight = scenario.uav.flight_kwargs()

    def positions(self, state: Tensor) -> Tensor:
        """``[B, N, 3]`` current UAV positions [m] decoded from global states ``[B, N, S]``."""
        uavs = state[:, 0, self.layout.uavs].to(torch.float64).unflatten(-1, (-1, 4))
        half = self.scenario.area_length_m / 2
        height = self.scenario.h_max_m - self.scenario.h_min_m
        return torch.stack(
            (
                uavs[..., 0] * half,
                uavs[..., 1] * half,
                self.scenario.h_min_m + uavs[..., 2] * height,
            ),
            dim=-1,
        )

    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = True) -> PolicyOutput:
        """Actions flying every task's swarm to its assigned slots with weight 1."""
        starts = self.positions(state.cpu())
        targets = torch.stack([assign_slots(start, self.slots, **self.flight) for start in starts])
        scaled = (targets - self.low) / torch.where(self.span > 0, self.span, 1.0)
        actions = torch.cat((scaled.clamp(0.0, 1.0), torch.ones_like(scaled[..., :1])), dim=-1)
        actions = actions.to(device=self.device, dtype=self.dtype)
        return PolicyOutput(
            actions, torch.zeros(actions.shape[:-1], dtype=self.dtype, device=self.device)
        )

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Nothing to learn."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """No state."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """No state."""
