"""The C5 separation safety layer (beyond the paper): a batched projection of decided formations.

The paper only penalises pairs of UAVs closer than d_min (constraint C5, a reward penalty), so a
learned decision can break C5 at deployment. :func:`separate` restores it after the decision:
every pair closer than the env's violation test (``d < d_min - SEPARATION_TOLERANCE_M``) is
pushed apart symmetrically along the line joining the two UAVs, each UAV by half the deficit to
``d_min + margin_m`` (a Jacobi round of position-based dynamics, Mueller et al. 2007; the pushes
on a UAV are summed and divided by the square root of its number of violating pairs: exact for
an isolated pair, and between PBD's averaging, slow to spread a dense cluster, and the plain
sum, which overshoots), then clipped to the flight box; repeated until no pair violates or
``max_iterations``. Pairs that already respect C5 are never moved, so a feasible formation comes
back unchanged. Coincident UAVs (closer than ``coincident_m``) have no line between them: they
are pushed along the difference of two fixed per-UAV unit vectors (a Fibonacci sphere, or a
circle in the horizontal plane), which is antisymmetric in the pair and distinct for every pair.

The env applies it to the decided targets before the flight when
:attr:`~uavcb.env.core.EnvConfig.enforce_separation` is on, so the flight energy of the moved
targets is what the swarm spends (:func:`separation_info` reports what the layer changed).
Shapes: ``B`` tasks, ``N`` UAVs; any device and floating dtype; no loop over tasks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

import torch
from torch import Tensor

from uavcb.env.actions import ActionMap
from uavcb.env.features import SEPARATION_TOLERANCE_M
from uavcb.physics.array import pairwise_distances
from uavcb.physics.energy import flight_energy
from uavcb.scenario import Scenario
from uavcb.validation import check_choice, check_int

__all__ = [
    "SAFETY_INFO",
    "SafetyConfig",
    "no_separation_info",
    "separate",
    "separate_actions",
    "separation_info",
    "violated_pairs",
]

TieBreak = Literal["sphere", "horizontal"]
"""Directions of coincident UAVs (:attr:`SafetyConfig.tie_break`)."""
BoxClipping = Literal["every_iteration", "final"]
"""When the positions are clipped to the flight box (:attr:`SafetyConfig.box_clipping`)."""

SAFETY_INFO: tuple[str, ...] = (
    "violated_pairs_decided",
    "safety_energy_j",
    "safety_displacement_m",
)
"""The env's ``info`` keys of the safety layer, each ``[B]``: violating pairs of the decided
targets (``violated_pairs`` counts the flown ones), the flight energy the layer added [J] and the
largest distance it moved a UAV [m]."""


@dataclass(frozen=True, kw_only=True)
class SafetyConfig:
    """The C5 projection's choices (docs/assumptions.md)."""

    margin_m: float = 1e-3
    """A violating pair is pushed to d_min + margin_m apart [m] (headroom for float32)."""
    max_iterations: int = 1000
    """Most push-apart rounds; the projection stops earlier once no pair violates."""
    tie_break: str = "sphere"
    """Coincident UAVs separate along per-UAV directions on a Fibonacci 'sphere' or on a circle
    in the 'horizontal' plane (keeps altitudes: climbing is the dearest move)."""
    coincident_m: float = 1e-6
    """UAVs closer than this [m] count as coincident (their joining line is undefined)."""
    box_clipping: str = "every_iteration"
    """Clip to the flight box after 'every_iteration' (alternating projections: the result is
    in the box and C5-feasible) or only once at the 'final' round (walls may undo pushes)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ValueError(f"margin_m must be finite and >= 0, got {self.margin_m!r}")
        if not (math.isfinite(self.coincident_m) and self.coincident_m > 0):
            raise ValueError(f"coincident_m must be finite and > 0, got {self.coincident_m!r}")
        check_int(self, "max_iterations")
        check_choice(self, "tie_break", get_args(TieBreak))
        check_choice(self, "box_clipping", get_args(BoxClipping))


def violated_pairs(positions: Tensor, d_min_m: float) -> Tensor:
    """``[B]`` pairs of ``positions [B, N, 3]`` closer than ``d_min_m - SEPARATION_TOLERANCE_M``
    (the env's C5 test)."""
    n = positions.shape[-2]
    upper = torch.ones(n, n, dtype=torch.bool, device=positions.device).triu(diagonal=1)
    close = (pairwise_distances(positions) < d_min_m - SEPARATION_TOLERANCE_M) & upper
    return close.sum(dim=(-1, -2)).to(positions.dtype)


def _tie_directions(num_uavs: int, kind: str, like: Tensor) -> Tensor:
    """``[N, N, 3]`` unit vectors u_ij = (s_i - s_j) / |s_i - s_j| of fixed per-UAV directions
    s_k (zero on the diagonal): antisymmetric, so a coincident pair separates symmetrically."""
    k = torch.arange(num_uavs, dtype=torch.float64)
    if kind == "sphere":  # Fibonacci sphere: golden-angle azimuths, uniform heights
        z = 1.0 - 2.0 * (k + 0.5) / num_uavs
        azimuth = k * math.pi * (3.0 - math.sqrt(5.0))
    else:
        z = torch.zeros_like(k)
        azimuth = 2.0 * math.pi * k / num_uavs
    radius = torch.sqrt(1.0 - z**2)
    s = torch.stack((radius * torch.cos(azimuth), radius * torch.sin(azimuth), z), dim=-1)
    pair = s.unsqueeze(-2) - s.unsqueeze(-3)
    norm = torch.linalg.vector_norm(pair, dim=-1, keepdim=True)
    return (pair / norm.clamp_min(1e-12)).to(dtype=like.dtype, device=like.device)


def separate(positions: Tensor, scenario: Scenario, config: SafetyConfig | None = None) -> Tensor:
    """Positions with every pair at least d_min apart and every UAV in the flight box.

    Args:
        positions: ``[B, N, 3]`` decided positions [m] (inside the flight box).
        scenario: d_min and the flight box.
        config: margin, iterations, tie-breaking and box clipping; ``None`` = the defaults.

    Returns:
        ``[B, N, 3]`` projected positions [m], same dtype and device; unchanged where no pair
        violates. Pairs may still violate after ``max_iterations`` rounds (count them with
        :func:`violated_pairs`), or with ``box_clipping='final'``.
    """
    config = SafetyConfig() if config is None else config
    n = positions.shape[-2]
    low = torch.as_tensor(scenario.box_low, dtype=positions.dtype, device=positions.device)
    high = torch.as_tensor(scenario.box_high, dtype=positions.dtype, device=positions.device)
    trigger = scenario.d_min_m - SEPARATION_TOLERANCE_M
    target = scenario.d_min_m + config.margin_m
    ties = _tie_directions(n, config.tie_break, positions)
    eye = torch.eye(n, dtype=torch.bool, device=positions.device)
    # Only the tasks with a violating pair move: a task without one gets no push (and clipping
    # is idempotent), so each round works on the tasks that still violate (the same numbers
    # as rounds over every task, at the cost of the few that need them).
    x = positions.clone()  # in the input's memory layout, as the result (later sums round alike)
    active = torch.arange(x.shape[0], device=x.device)
    moving = positions
    for _ in range(config.max_iterations):
        difference = moving.unsqueeze(-2) - moving.unsqueeze(-3)  # [A, N, N, 3]: x_i - x_j
        distance = torch.linalg.vector_norm(difference, dim=-1)
        close = (distance < trigger) & ~eye
        violating = close.flatten(1).any(dim=-1)
        if not bool(violating.any()):
            break
        active, moving = active[violating], moving[violating]
        difference, distance, close = difference[violating], distance[violating], close[violating]
        line = difference / distance.clamp_min(config.coincident_m).unsqueeze(-1)
        direction = torch.where((distance < config.coincident_m).unsqueeze(-1), ties, line)
        push = torch.where(close, (target - distance) / 2, 0.0)  # [A, N, N] each UAV's half
        count = close.sum(dim=-1, keepdim=True).clamp_min(1).to(x.dtype)  # [A, N, 1]
        moving = moving + (push.unsqueeze(-1) * direction).sum(dim=-2) / count.sqrt()
        if config.box_clipping == "every_iteration":
            moving = torch.maximum(torch.minimum(moving, high), low)
        x.index_copy_(0, active, moving)
    return torch.maximum(torch.minimum(x, high), low)


def separate_actions(
    actions: Tensor, scenario: Scenario, config: SafetyConfig | None = None
) -> Tensor:
    """:func:`separate` on absolute actions ``[B, N, 4]`` in [0, 1] (the paper's map of x, y, z
    onto the flight box, :class:`~uavcb.env.actions.ActionMap`); the weights are kept. Returns
    ``[B, N, 4]`` absolute actions."""
    absolute = ActionMap(scenario)
    targets, weights = absolute.targets(actions)
    return absolute.actions(separate(targets, scenario, config), weights)


def separation_info(
    start: Tensor,
    decided: Tensor,
    flown: Tensor,
    flown_energy_j: Tensor,
    d_min_m: float,
    **flight: Any,
) -> dict[str, Tensor]:
    """What the layer changed: the :data:`SAFETY_INFO` entries, each ``[B]``.

    Args:
        start: ``[B, N, 3]`` start positions [m].
        decided: ``[B, N, 3]`` the policy's targets [m].
        flown: ``[B, N, 3]`` the projected targets the swarm flew to [m].
        flown_energy_j: ``[B, N]`` flight energy to ``flown`` [J].
        d_min_m: the minimum separation [m].
        **flight: keyword arguments of :func:`uavcb.physics.flight_energy`.
    """
    decided_energy = flight_energy(start, decided, **flight).energy_j
    return {
        "violated_pairs_decided": violated_pairs(decided, d_min_m),
        "safety_energy_j": (flown_energy_j - decided_energy).sum(dim=-1),
        "safety_displacement_m": torch.linalg.vector_norm(flown - decided, dim=-1).amax(dim=-1),
    }


def no_separation_info(flown_violated_pairs: Tensor) -> dict[str, Tensor]:
    """The :data:`SAFETY_INFO` entries without the layer: the decided targets are flown."""
    zeros = torch.zeros_like(flown_violated_pairs)
    return {
        "violated_pairs_decided": flown_violated_pairs,
        "safety_energy_j": zeros,
        "safety_displacement_m": zeros,
    }
