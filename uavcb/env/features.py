"""Observations, global states and rewards of the UVAA Markov game (paper Sec. 4.1).

All functions are pure and vectorised over tasks and agents: tensors are ``[B, N, ...]``
(B tasks, N agents) and results do not depend on the order in which agents are listed.

Features are normalised by fixed, documented scales so that every entry lies in a known
bounded interval (the Gymnasium ``Box`` of the adapter):

* angles: ``theta / pi`` in [0, 1], ``phi / pi`` in [-1, 1];
* distances inside the flight box: divided by its space diagonal ``D_box``, in [0, 1];
* box coordinates: ``x / (L/2)``, ``y / (L/2)`` in [-1, 1], ``(z - H_min) / (H_max - H_min)``
  in [0, 1] (0 when H_min = H_max);
* BS coordinates (plain observation only): divided by the largest training BS distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import torch
from torch import Tensor

from uavcb.physics.array import direction_to, pairwise_distances
from uavcb.scenario import Scenario

__all__ = [
    "SEPARATION_TOLERANCE_M",
    "ObservationKind",
    "GlobalStateKind",
    "RewardConfig",
    "Geometry",
    "geometry",
    "reference_point",
    "EnhancedLayout",
    "StateLayout",
    "observation_dim",
    "state_dim",
    "observation_bounds",
    "observe",
    "global_state",
    "RewardTerms",
    "reward_terms",
    "total_reward",
]

SEPARATION_TOLERANCE_M = 1e-4
"""A pair closer than d_min by less than this [m] is not a violation: float32 positions near
100 m carry ~1e-5 m of rounding, so a formation at exactly d_min spacing must not count."""

ObservationKind = Literal["enhanced", "plain"]
GlobalStateKind = Literal["agent_specific", "ep", "fp"]


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Weights and normalisation scales of the reward (paper Eq. 13-14).

    ``r_i = w1 r_TR + w2 r_H_i + w3 r_EC_i + w4 r_U2B_i + w5 r_U2U_i - p v_i`` with
    ``r_TR = G P_t / (N P_t) = G / N`` (shared), ``r_H_i = z_i / H_max``,
    ``r_EC_i = -E_i / E_ref``, ``r_U2B_i = -d_ir / D_box``,
    ``r_U2U_i = -(sum_j d_ji + d_io) / (N D_box)`` (kappa = N D_box) and ``v_i`` the number of
    UAVs closer than d_min to UAV i. ``E_ref`` is the energy of flying the box's horizontal
    diagonal and climbing H_max - H_min.
    """

    weights: tuple[float, float, float, float, float] = (100.0, 4.0, 30.0, 12.0, 5.0)
    """(w1 TR, w2 H, w3 EC, w4 U2B, w5 U2U) of paper Sec. 5.1."""
    violation_penalty: float = 10.0
    """Penalty per UAV closer than d_min to this agent (the paper's 'negative reward', size
    unstated; 10 makes any violation cost more than the other terms can gain, so C5 holds)."""

    def __post_init__(self) -> None:
        if len(self.weights) != 5 or not all(math.isfinite(w) for w in self.weights):
            raise ValueError(f"reward weights must be 5 finite numbers, got {self.weights!r}")
        if not (math.isfinite(self.violation_penalty) and self.violation_penalty >= 0):
            raise ValueError(
                f"violation_penalty must be a finite number >= 0, got {self.violation_penalty!r}"
            )


class Geometry(NamedTuple):
    """Geometric quantities of B formations of N UAVs toward their BS (all SI)."""

    origin: Tensor
    """``[B, 3]`` UVAA origin (centroid) [m]."""
    bs_theta: Tensor
    """``[B, N]`` polar angle of the BS seen from each UAV [rad]."""
    bs_phi: Tensor
    """``[B, N]`` azimuth of the BS seen from each UAV [rad]."""
    to_reference: Tensor
    """``[B, N]`` distance from each UAV to the reference point d_i = d_ir [m]."""
    to_origin: Tensor
    """``[B, N]`` distance from each UAV to the UVAA origin d_io [m]."""
    pairwise: Tensor
    """``[B, N, N]`` distances between UAVs d_ji [m] (zero diagonal)."""
    to_others: Tensor
    """``[B, N, N-1]`` row i: distances d_ji to every j != i, in index order [m]."""
    reference: Tensor
    """``[B, 3]`` reference point (x', y', z') [m]."""


def reference_point(bs_position: Tensor, scenario: Scenario) -> Tensor:
    """The point of the flight box closest to the BS (paper Sec. 4.1.1).

    Args:
        bs_position: ``[..., 3]`` BS position [m].

    Returns:
        ``[..., 3]`` reference point (x', y', z') [m]: the BS clamped to the box.
    """
    low = torch.tensor(scenario.box_low, dtype=bs_position.dtype, device=bs_position.device)
    high = torch.tensor(scenario.box_high, dtype=bs_position.dtype, device=bs_position.device)
    return torch.minimum(torch.maximum(bs_position, low), high)


def geometry(positions: Tensor, bs_position: Tensor, scenario: Scenario) -> Geometry:
    """Geometry of formations ``positions [B, N, 3]`` toward ``bs_position [B, 3]`` (metres)."""
    origin = positions.mean(dim=-2)
    reference = reference_point(bs_position, scenario)
    theta, phi, _ = direction_to(positions, bs_position.unsqueeze(-2))
    pairwise = pairwise_distances(positions)
    return Geometry(
        origin=origin,
        bs_theta=theta,
        bs_phi=phi,
        to_reference=torch.linalg.vector_norm(positions - reference.unsqueeze(-2), dim=-1),
        to_origin=torch.linalg.vector_norm(positions - origin.unsqueeze(-2), dim=-1),
        pairwise=pairwise,
        to_others=_others(pairwise),
        reference=reference,
    )


def _other_indices(n: int, device: torch.device) -> Tensor:
    """``[N, N-1]`` long: row i lists every j != i in index order."""
    columns = torch.arange(n - 1, device=device).unsqueeze(0).expand(n, -1)
    rows = torch.arange(n, device=device).unsqueeze(1)
    return columns + (columns >= rows).long()


def _others(matrix: Tensor) -> Tensor:
    """``[B, N, N]`` -> ``[B, N, N-1]``: row i without its diagonal entry, j in index order."""
    index = _other_indices(matrix.shape[-1], matrix.device)
    return torch.gather(matrix, -1, index.expand(*matrix.shape[:-1], -1))


def _normalised_box_coordinates(points: Tensor, scenario: Scenario) -> Tensor:
    """``[..., 3]`` box coordinates -> ``x/(L/2), y/(L/2), (z-H_min)/(H_max-H_min)``."""
    half = scenario.area_length_m / 2
    height = max(scenario.h_max_m - scenario.h_min_m, 1e-9)
    # float32 corners can round past the float64 scales: clamp to the documented bounds
    return torch.stack(
        (
            (points[..., 0] / half).clamp(-1.0, 1.0),
            (points[..., 1] / half).clamp(-1.0, 1.0),
            ((points[..., 2] - scenario.h_min_m) / height).clamp(0.0, 1.0),
        ),
        dim=-1,
    )


@dataclass(frozen=True)
class EnhancedLayout:
    """Named slices of the enhanced observation (paper Eq. 10) of N agents."""

    num_agents: int

    theta = 0
    """theta_i / pi: polar angle of the BS seen from UAV i."""
    phi = 1
    """phi_i / pi: azimuth of the BS seen from UAV i."""
    to_reference = 2
    """d_i / D_box: distance to the reference point."""
    to_origin = 3
    """d_io / D_box: distance to the UVAA origin."""
    weight = 4
    """I_i: own excitation weight."""

    @property
    def others(self) -> slice:
        """(d_ji / D_box, I_j) for every j != i in index order, interleaved."""
        return slice(5, 5 + 2 * (self.num_agents - 1))

    @property
    def reference(self) -> slice:
        """(x', y', z') of the reference point, normalised box coordinates."""
        return slice(self.others.stop, self.others.stop + 3)

    @property
    def size(self) -> int:
        """O = 5 + 2 (N - 1) + 3."""
        return self.reference.stop


@dataclass(frozen=True)
class StateLayout:
    """Named slices of the EP and agent-specific global states of N agents."""

    num_agents: int

    @property
    def uavs(self) -> slice:
        """Every UAV's normalised (x, y, z, I), in index order: 4 N values."""
        return slice(0, 4 * self.num_agents)

    @property
    def reference(self) -> slice:
        """Reference point, normalised box coordinates."""
        return slice(self.uavs.stop, self.uavs.stop + 3)

    @property
    def environment_size(self) -> int:
        """EP size 4 N + 3."""
        return self.reference.stop

    @property
    def own(self) -> slice:
        """Agent-specific (theta_i, phi_i, d_i, d_io) as in the enhanced observation."""
        return slice(self.environment_size, self.environment_size + 4)

    @property
    def others(self) -> slice:
        """Agent-specific d_ji / D_box for j != i."""
        return slice(self.own.stop, self.own.stop + self.num_agents - 1)

    @property
    def agent_specific_size(self) -> int:
        """AS size 4 N + 3 + 4 + (N - 1)."""
        return self.others.stop


def observation_dim(kind: ObservationKind, num_agents: int) -> int:
    """Length O of one agent's observation.

    ``enhanced`` (paper Eq. 10, :class:`EnhancedLayout`): ``5 + 2 (N - 1) + 3``.
    ``plain``: own (x, y, z, I), the others' (x, y, z, I) in index order, BS (x, y, z):
    ``4 N + 3``.
    """
    return {"enhanced": EnhancedLayout(num_agents).size, "plain": 4 * num_agents + 3}[kind]


def state_dim(kind: GlobalStateKind, observation: ObservationKind, num_agents: int) -> int:
    """Length S of one agent's global state (:class:`StateLayout`).

    ``ep``: all UAV (x, y, z, I) and the reference point, ``4 N + 3``; ``fp``: all local
    observations, ``N O``; ``agent_specific``: EP plus agent i's (theta_i, phi_i, d_i, d_io) and
    {d_ji}_{j != i}, ``4 N + 3 + 4 + (N - 1)``.
    """
    layout = StateLayout(num_agents)
    return {
        "ep": layout.environment_size,
        "fp": num_agents * observation_dim(observation, num_agents),
        "agent_specific": layout.agent_specific_size,
    }[kind]


def observation_bounds(kind: ObservationKind, num_agents: int) -> tuple[Tensor, Tensor]:
    """``([O], [O])`` lower and upper bounds of every observation entry (float64)."""
    if kind == "enhanced":
        layout = EnhancedLayout(num_agents)
        low = torch.zeros(layout.size, dtype=torch.float64)
        high = torch.ones(layout.size, dtype=torch.float64)
        low[layout.phi] = -1.0
        low[layout.reference.start : layout.reference.start + 2] = -1.0
        return low, high
    # Plain: BS coordinates are unbounded (evaluation may go beyond the training range).
    low = torch.tensor(
        [-1.0, -1.0, 0.0, 0.0] * num_agents + [-math.inf, -math.inf, 0.0], dtype=torch.float64
    )
    high = torch.tensor(
        [1.0, 1.0, 1.0, 1.0] * num_agents + [math.inf, math.inf, 0.0], dtype=torch.float64
    )
    return low, high


def _per_uav(positions: Tensor, weights: Tensor, scenario: Scenario) -> Tensor:
    """``[B, N, 4]``: every UAV's normalised (x, y, z, I)."""
    return torch.cat(
        (_normalised_box_coordinates(positions, scenario), weights.unsqueeze(-1)), dim=-1
    )


def _own_features(geo: Geometry, scenario: Scenario) -> Tensor:
    """``[B, N, 4]``: (theta_i / pi, phi_i / pi, d_i / D_box, d_io / D_box)."""
    diagonal = scenario.box_diagonal_m
    return torch.stack(
        (
            geo.bs_theta / math.pi,
            geo.bs_phi / math.pi,
            (geo.to_reference / diagonal).clamp(max=1.0),
            (geo.to_origin / diagonal).clamp(max=1.0),
        ),
        dim=-1,
    )


def _others_weights(weights: Tensor) -> Tensor:
    """``[B, N] -> [B, N, N-1]``: row i holds I_j for every j != i, in index order."""
    batch, n = weights.shape
    index = _other_indices(n, weights.device).expand(batch, n, n - 1)
    return weights.unsqueeze(1).expand(batch, n, n).gather(-1, index)


def observe(
    kind: ObservationKind,
    positions: Tensor,
    weights: Tensor,
    bs_position: Tensor,
    scenario: Scenario,
    geo: Geometry | None = None,
) -> Tensor:
    """Local observations of all agents, ``[B, N, O]`` (layout: :func:`observation_dim`).

    Args:
        kind: ``"enhanced"`` (paper Eq. 10) or ``"plain"`` (ablation).
        positions: ``[B, N, 3]`` UAV positions [m].
        weights: ``[B, N]`` excitation current weights.
        bs_position: ``[B, 3]`` BS position [m].
        geo: precomputed :func:`geometry`, optional.
    """
    batch, n = weights.shape
    if kind == "plain":
        per_uav = _per_uav(positions, weights, scenario)  # [B, N, 4]
        others = per_uav[:, _other_indices(n, positions.device), :]  # [B, N, N-1, 4]
        bs = (bs_position / scenario.bs_distance_range_m[1]).unsqueeze(-2).expand(batch, n, 3)
        return torch.cat((per_uav, others.flatten(start_dim=-2), bs), dim=-1)
    if kind != "enhanced":
        raise ValueError(f"observation must be 'enhanced' or 'plain', got {kind!r}")
    geo = geometry(positions, bs_position, scenario) if geo is None else geo
    # Built from contiguous pieces in EnhancedLayout order (writes into strided slices of a
    # preallocated output are ~10x slower on CPU).
    # (d_ji, I_j) interleaved, [B, N, 2 (N-1)]: a complex tensor stores (real, imag) pairs, and
    # building it is ~6x faster on CPU than stacking along a last axis of size 2.
    others = torch.view_as_real(
        torch.complex(
            (geo.to_others / scenario.box_diagonal_m).clamp(max=1.0), _others_weights(weights)
        )
    ).flatten(start_dim=-2)
    reference = _normalised_box_coordinates(geo.reference, scenario)
    return torch.cat(
        (
            _own_features(geo, scenario),
            weights.unsqueeze(-1),
            others,
            reference.unsqueeze(1).expand(batch, n, 3),
        ),
        dim=-1,
    )


def global_state(
    kind: GlobalStateKind,
    observations: Tensor,
    positions: Tensor,
    weights: Tensor,
    geo: Geometry,
    scenario: Scenario,
) -> Tensor:
    """Per-agent global states ``[B, N, S]`` (layout: :class:`StateLayout`).

    EP and FP are the same for every agent and are returned as expanded (read-only) views.

    Args:
        kind: ``"agent_specific"`` (HATRPO-UCB), ``"ep"`` or ``"fp"``.
        observations: ``[B, N, O]`` local observations (for FP).
        positions: ``[B, N, 3]`` UAV positions [m].
        weights: ``[B, N]`` excitation current weights.
        geo: :func:`geometry` of the formation.
    """
    batch, n = weights.shape
    if kind == "fp":
        return observations.flatten(start_dim=-2).unsqueeze(-2).expand(batch, n, -1)
    layout = StateLayout(n)
    reference = _normalised_box_coordinates(geo.reference, scenario)
    environment = torch.cat(
        (_per_uav(positions, weights, scenario).flatten(start_dim=-2), reference), dim=-1
    )  # [B, 4N + 3]
    if kind == "ep":
        return environment.unsqueeze(-2).expand(batch, n, -1)
    if kind != "agent_specific":
        raise ValueError(f"global_state must be 'agent_specific', 'ep' or 'fp', got {kind!r}")
    return torch.cat(
        (
            environment.unsqueeze(-2).expand(batch, n, layout.environment_size),
            _own_features(geo, scenario),
            (geo.to_others / scenario.box_diagonal_m).clamp(max=1.0),
        ),
        dim=-1,
    )


class RewardTerms(NamedTuple):
    """The reward terms before weighting (paper Eq. 13-14), normalised to about [0, 1]."""

    transmission: Tensor
    """``[B]`` shared r_TR = G / N."""
    height: Tensor
    """``[B, N]`` r_H_i = z_i / H_max."""
    energy: Tensor
    """``[B, N]`` r_EC_i = -E_i / E_ref."""
    to_bs: Tensor
    """``[B, N]`` r_U2B_i = -d_ir / D_box."""
    cohesion: Tensor
    """``[B, N]`` r_U2U_i = -(sum_j d_ji + d_io) / (N D_box)."""
    violations: Tensor
    """``[B, N]`` number of other UAVs closer than d_min to UAV i."""


def reward_terms(
    gain: Tensor,
    positions: Tensor,
    energy_j: Tensor,
    geo: Geometry,
    scenario: Scenario,
    reference_energy_j: float,
) -> RewardTerms:
    """Normalised reward terms of every agent.

    Args:
        gain: ``[B]`` linear array gain toward the BS.
        positions: ``[B, N, 3]`` positions flown to [m].
        energy_j: ``[B, N]`` flight energy of each UAV [J].
        geo: :func:`geometry` of the new formation.
        reference_energy_j: ``E_ref`` [J].
    """
    n = positions.shape[-2]
    diagonal = scenario.box_diagonal_m
    too_close = (geo.pairwise < scenario.d_min_m - SEPARATION_TOLERANCE_M) & ~torch.eye(
        n, dtype=torch.bool, device=positions.device
    )
    return RewardTerms(
        transmission=gain / n,
        height=positions[..., 2] / scenario.h_max_m,
        energy=-energy_j / reference_energy_j,
        to_bs=-geo.to_reference / diagonal,
        cohesion=-(geo.pairwise.sum(dim=-1) + geo.to_origin) / (n * diagonal),
        violations=too_close.sum(dim=-1).to(positions.dtype),
    )


def total_reward(terms: RewardTerms, config: RewardConfig) -> Tensor:
    """``[B, N]`` per-agent reward (paper Eq. 14) minus the d_min penalty."""
    w_tr, w_h, w_ec, w_u2b, w_u2u = config.weights
    return (
        w_tr * terms.transmission.unsqueeze(-1)
        + w_h * terms.height
        + w_ec * terms.energy
        + w_u2b * terms.to_bs
        + w_u2u * terms.cohesion
        - config.violation_penalty * terms.violations
    )
