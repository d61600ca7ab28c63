"""The fixed baselines as policies of the learners' interface: LAA, RAA and stay.

LAA and RAA (paper Sec. 5.1): the swarm flies to a fixed geometric formation centred in the
flight box, uniformly excited, each UAV taking the slot that minimises the total flight energy
(Hungarian assignment). A swarm already in formation stays where it is (zero energy): the
paper's "/" for the second BS. Stay (beyond the paper): every UAV keeps its start position, all
I = 1 -- the simplest decision a learned one has to beat (zero flight energy).

The policy reads the UAVs' current positions from the global state, whose first 4N entries are
every UAV's normalised (x, y, z, I) for the ``ep`` and ``agent_specific`` kinds, and turns its
targets into actions of the env's action mode (:class:`~uavcb.env.actions.ActionMap`; in the
displacement mode a slot further than the range is approached as far as the range allows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import torch
from torch import Tensor

from uavcb.algos.base import EnvSpec, PolicyOutput, Rollout
from uavcb.baselines.geometric import FORMATIONS, assign_slots
from uavcb.env.actions import ActionMap
from uavcb.env.features import StateLayout
from uavcb.scenario import Scenario

__all__ = ["FormationConfig", "FormationPolicy", "StayConfig", "StayPolicy"]

ConfigT = TypeVar("ConfigT")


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


@dataclass(frozen=True, kw_only=True)
class StayConfig:
    """The stay baseline."""

    weight: float = 1.0
    """Excitation weight of every UAV, in [0, 1]."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.weight <= 1.0:
            raise ValueError(f"weight must be in [0, 1], got {self.weight!r}")


class _FixedPolicy(Generic[ConfigT]):
    """What the fixed baselines share: the UAV positions read from the global state, actions
    from target positions, nothing to learn.

    Args:
        spec: sizes of the game; ``spec.scenario`` must be set.
        config: the baseline's config.
        seed: unused (the policy is deterministic); kept for the common constructor.
        device, dtype: of the returned actions.
    """

    def __init__(
        self,
        spec: EnvSpec,
        config: ConfigT,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if spec.scenario is None:
            raise ValueError("a fixed policy needs the scenario (EnvSpec.scenario)")
        scenario: Scenario = spec.scenario
        self.config, self.scenario = config, scenario
        self.layout = StateLayout(spec.num_agents)
        expected = (self.layout.environment_size, self.layout.agent_specific_size)
        if spec.state_dim not in expected:
            raise ValueError(
                "fixed baselines read positions from the 'ep' or 'agent_specific' global "
                f"state (size {expected[0]} or {expected[1]}), got state size {spec.state_dim}"
            )
        self.device, self.dtype = torch.device(device), dtype
        self.action_map = ActionMap(scenario) if spec.action_map is None else spec.action_map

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

    def output(self, starts: Tensor, targets: Tensor, weight: float) -> PolicyOutput:
        """Actions flying from ``starts`` to ``targets [B, N, 3]`` [m] with every weight
        ``weight`` (log-probs zero)."""
        weights = torch.full_like(targets[..., 0], weight)
        actions = self.action_map.actions(targets, weights, starts)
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


class FormationPolicy(_FixedPolicy[FormationConfig]):
    """Fly to a geometric formation, slots assigned by minimum energy; nothing to learn.

    Args:
        spec: sizes of the game; ``spec.scenario`` must be set.
        config: which formation.
        seed, device, dtype: as ``_FixedPolicy``.
    """

    def __init__(
        self,
        spec: EnvSpec,
        config: FormationConfig,
        seed: int = 0,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__(spec, config, seed, device, dtype)
        options = {"spacing_m": config.spacing_m, "altitude_m": config.altitude_m}
        self.slots = FORMATIONS[config.formation](self.scenario, dtype=torch.float64, **options)
        self.flight = self.scenario.uav.flight_kwargs()

    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = True) -> PolicyOutput:
        """Actions flying every task's swarm to its assigned slots with weight 1."""
        starts = self.positions(state.cpu())
        targets = torch.stack([assign_slots(start, self.slots, **self.flight) for start in starts])
        return self.output(starts, targets, 1.0)


class StayPolicy(_FixedPolicy[StayConfig]):
    """Every UAV keeps its current position, every weight ``config.weight``; nothing to learn
    (constructor as ``_FixedPolicy``)."""

    @torch.no_grad()
    def act(self, obs: Tensor, state: Tensor, deterministic: bool = True) -> PolicyOutput:
        """Actions keeping every task's swarm where it is."""
        starts = self.positions(state.cpu())
        return self.output(starts, starts, self.config.weight)
