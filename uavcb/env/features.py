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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple, TypeVar

import torch
from torch import Tensor

from uavcb.physics.array import direction_to, pairwise_distances
from uavcb.scenario import Scenario

__all__ = [
    "SEPARATION_TOLERANCE_M",
    "ObservationKind",
    "ObservationFrame",
    "OBSERVATION_FRAMES",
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
    "observation_and_state",
    "REWARD_SCALES",
    "RewardNorms",
    "reward_norms",
    "RewardWeights",
    "reward_weights",
    "per_task",
    "RewardTerms",
    "reward_terms",
    "total_reward",
]

SEPARATION_TOLERANCE_M = 1e-4
"""A pair closer than d_min by less than this [m] is not a violation: float32 positions near
100 m carry ~1e-5 m of rounding, so a formation at exactly d_min spacing must not count."""

ObservationKind = Literal["enhanced", "plain"]
GlobalStateKind = Literal["agent_specific", "ep", "fp"]
ObservationFrame = Literal["bs", "reference"]
"""What the enhanced observation's angles look at: the BS or the reference point."""
OBSERVATION_FRAMES: tuple[ObservationFrame, ...] = ("bs", "reference")


REWARD_SCALES: tuple[str, ...] = ("energy_scale", "to_bs_scale", "cohesion_scale")
"""The :class:`RewardConfig` factors of the reward's normalisation scales
(:class:`RewardNorms`)."""


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Weights and normalisation scales of the reward (paper Eq. 13-14).

    ``r_i = w1 r_TR + w2 r_H_i + w3 r_EC_i + w4 r_U2B_i + w5 r_U2U_i - p v_i`` with
    ``r_TR = G P_t / (N P_t) = G / N`` (shared), ``r_H_i = z_i / H_max``,
    ``r_EC_i = -E_i / E_ref``, ``r_U2B_i = -d_ir / D_box``,
    ``r_U2U_i = -(sum_j d_ji + d_io) / kappa`` and ``v_i`` the number of UAVs closer than d_min
    to UAV i. The scales (unstated by the paper) are the defaults below times their factors:
    ``E_ref = energy_scale x`` the energy of flying the box's horizontal diagonal and climbing
    H_max - H_min, ``D_U2B = to_bs_scale x D_box`` (the box's space diagonal) and
    ``kappa = cohesion_scale x N D_box``; ``uavcb reproduce reward-scale`` studies them.
    """

    weights: tuple[float, float, float, float, float] = (100.0, 4.0, 30.0, 12.0, 5.0)
    """(w1 TR, w2 H, w3 EC, w4 U2B, w5 U2U) of paper Sec. 5.1."""
    violation_penalty: float = 10.0
    """Penalty per UAV closer than d_min to this agent (the paper's 'negative reward', size
    unstated; 10 makes any violation cost more than the other terms can gain, so C5 holds)."""
    energy_scale: float = 1.0
    """Factor of the energy reference E_ref (1 = the box diagonal and climb) [-]."""
    to_bs_scale: float = 1.0
    """Factor of the U2B distance scale (1 = D_box) [-]."""
    cohesion_scale: float = 1.0
    """Factor of the U2U scale kappa (1 = N D_box) [-]."""

    @property
    def vector_weights(self) -> tuple[float, ...]:
        """The weights of :func:`reward_vector` whose dot product is the scalar reward:
        ``(w1, ..., w5, violation_penalty)``."""
        return (*self.weights, self.violation_penalty)

    def __post_init__(self) -> None:
        for name in REWARD_SCALES:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if len(self.weights) != 5 or not all(math.isfinite(w) for w in self.weights):
            raise ValueError(f"reward weights must be 5 finite numbers, got {self.weights!r}")
        if not (math.isfinite(self.violation_penalty) and self.violation_penalty >= 0):
            raise ValueError(
                f"violation_penalty must be a finite number >= 0, got {self.violation_penalty!r}"
            )


PREFERENCE_LOG_BASE = 4.0
"""The observed preference feature is ``log_4(s)`` of the energy preference s: [-1, 1] over
s in [1/4, 4], the same map at training and at evaluation whatever the range."""


@dataclass(frozen=True, kw_only=True)
class PreferenceConfig:
    """A preference the agents see (issue 22): the energy weight of the reward, per task.

    A conditioned task's energy reference is ``s E_ref`` (the reward's energy term
    ``-E_i / (s E_ref)``, on top of :attr:`RewardConfig.energy_scale`): s < 1 weighs the flight
    energy more, s > 1 less. Sampled tasks draw s log-uniform from :attr:`energy_scale_range`
    (after the rest of the task, so their start and BS are an unconditioned env's); explicit
    tasks without one get the range's geometric centre (a one-point range fixes s, the way to
    evaluate at a given preference). The agents observe ``log_4(s)``
    (:data:`PREFERENCE_LOG_BASE`) as the last entry of their observation and global state.
    """

    conditioned: bool = False
    """Draw, reward and observe a per-task preference (off = the paper's one fixed reward)."""
    energy_scale_range: tuple[float, float] = (1.0, 1.0)
    """Range [s_low, s_high] of the energy preference s [-] (log-uniform)."""

    def __post_init__(self) -> None:
        low, high = self.energy_scale_range
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
            raise ValueError(
                "preference.energy_scale_range must be two finite numbers 0 < low <= high, "
                f"got {tuple(self.energy_scale_range)!r}"
            )
        if not self.conditioned and (low, high) != (1.0, 1.0):
            raise ValueError(
                "preference.energy_scale_range needs preference.conditioned=true (a preference "
                "the agents cannot see would be noise in their reward)"
            )

    @property
    def size(self) -> int:
        """Entries the preference adds to an observation and a global state (0 or 1)."""
        return int(self.conditioned)

    @property
    def centre(self) -> float:
        """The range's geometric centre: the preference of explicit tasks without one."""
        low, high = self.energy_scale_range
        return math.sqrt(low * high)

    def feature_bounds(self) -> tuple[float, float]:
        """Bounds of the observed ``log_4(s)`` over the range."""
        low, high = self.energy_scale_range
        return math.log(low, PREFERENCE_LOG_BASE), math.log(high, PREFERENCE_LOG_BASE)


def preference_feature(energy_scale: Tensor) -> Tensor:
    """``[B]`` observed preference ``log_4(s)`` of ``[B]`` energy preferences s."""
    return torch.log(energy_scale) / math.log(PREFERENCE_LOG_BASE)


class Geometry(NamedTuple):
    """Geometric quantities of B formations of N UAVs toward their BS (all SI)."""

    origin: Tensor
    """``[B, 3]`` UVAA origin (centroid) [m]."""
    theta: Tensor
    """``[B, N]`` polar angle of the observed point (the BS, or the reference point in the
    ``reference`` frame) seen from each UAV [rad]."""
    phi: Tensor
    """``[B, N]`` azimuth of the observed point seen from each UAV [rad]."""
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


def geometry(
    positions: Tensor, bs_position: Tensor, scenario: Scenario, frame: ObservationFrame = "bs"
) -> Geometry:
    """Geometry of formations ``positions [B, N, 3]`` toward ``bs_position [B, 3]`` (metres);
    the angles look at the BS (``frame="bs"``) or at the reference point (``"reference"``)."""
    origin = positions.mean(dim=-2)
    reference = reference_point(bs_position, scenario)
    observed = bs_position if frame == "bs" else reference
    theta, phi, _ = direction_to(positions, observed.unsqueeze(-2))
    pairwise = pairwise_distances(positions)
    return Geometry(
        origin=origin,
        theta=theta,
        phi=phi,
        to_reference=_distance(positions, reference),
        to_origin=_distance(positions, origin),
        pairwise=pairwise,
        to_others=_others(pairwise),
        reference=reference,
    )


def _distance(positions: Tensor, point: Tensor) -> Tensor:
    """``[B, N]`` distances of ``positions [B, N, 3]`` to ``point [B, 3]`` [m]."""
    # Contiguous coordinate planes: norms over a last axis of 3, or strided planes, are slow on CPU.
    dx, dy, dz = torch.movedim(positions - point.unsqueeze(-2), -1, 0).contiguous()
    return dx.square().addcmul_(dy, dy).addcmul_(dz, dz).sqrt_()


@functools.lru_cache(maxsize=64)
def _other_indices(n: int, device: torch.device) -> Tensor:
    """``[N, N-1]`` long: row i lists every j != i in index order."""
    columns = torch.arange(n - 1, device=device).unsqueeze(0).expand(n, -1)
    rows = torch.arange(n, device=device).unsqueeze(1)
    return columns + (columns >= rows).long()


def _others(matrix: Tensor) -> Tensor:
    """``[B, N, N]`` -> ``[B, N, N-1]``: row i without its diagonal entry, j in index order."""
    batch, n, _ = matrix.shape
    flat = _other_indices(n, matrix.device) + n * torch.arange(n, device=matrix.device)[:, None]
    return matrix.reshape(batch, n * n).index_select(1, flat.flatten()).view(batch, n, n - 1)


def _normalised_box_coordinates(points: Tensor, scenario: Scenario) -> Tensor:
    """``[..., 3]`` box coordinates -> ``x/(L/2), y/(L/2), (z-H_min)/(H_max-H_min)``."""
    half = scenario.area_length_m / 2
    height = max(scenario.h_max_m - scenario.h_min_m, 1e-9)

    def constant(*values: float) -> Tensor:
        return torch.tensor(values, dtype=points.dtype, device=points.device)

    # float32 corners can round past the float64 scales: clamp to the documented bounds
    return torch.clamp(
        (points - constant(0.0, 0.0, scenario.h_min_m)) / constant(half, half, height),
        constant(-1.0, -1.0, 0.0),
        constant(1.0, 1.0, 1.0),
    )


@dataclass(frozen=True)
class EnhancedLayout:
    """Named slices of the enhanced observation (paper Eq. 10) of N agents."""

    num_agents: int

    theta = 0
    """theta_i / pi: polar angle of the BS (or the reference point) seen from UAV i."""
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
            geo.theta / math.pi,
            geo.phi / math.pi,
            (geo.to_reference / diagonal).clamp(max=1.0),
            (geo.to_origin / diagonal).clamp(max=1.0),
        ),
        dim=-1,
    )


class _TaskRow(NamedTuple):
    """Offsets of one task's feature row (``[B, F]``, F = 8 N + 3 + N^2), from which the
    enhanced observations and agent-specific states of all its agents are gathered."""

    uavs: int
    """4 N: every UAV's normalised (x, y, z, I), in index order."""
    reference: int
    """3: the reference point, normalised box coordinates."""
    own: int
    """4 N: every UAV's (theta / pi, phi / pi, d_i / D_box, d_io / D_box)."""
    pairs: int
    """N^2: d_ji / D_box (clamped to 1), UAV i's row then column j."""

    @classmethod
    def of(cls, n: int) -> _TaskRow:
        """The offsets for N = ``n`` agents."""
        return cls(uavs=0, reference=4 * n, own=4 * n + 3, pairs=8 * n + 3)


def _task_rows(positions: Tensor, weights: Tensor, geo: Geometry, scenario: Scenario) -> Tensor:
    """``[B, F]`` the feature rows of :class:`_TaskRow`, each piece written in place."""
    batch, n = weights.shape
    row = _TaskRow.of(n)
    rows = positions.new_empty(batch, row.pairs + n * n)
    rows[:, row.uavs : row.reference] = _per_uav(positions, weights, scenario).flatten(-2)
    rows[:, row.reference : row.own] = _normalised_box_coordinates(geo.reference, scenario)
    rows[:, row.own : row.pairs] = _own_features(geo, scenario).flatten(-2)
    pairs = rows[:, row.pairs :]
    torch.div(geo.pairwise.flatten(-2), scenario.box_diagonal_m, out=pairs).clamp_(max=1.0)
    return rows


@functools.lru_cache(maxsize=64)
def _gather_index(kind: str, n: int, device: torch.device) -> Tensor:
    """``[N * K]`` long: agent i's ``K`` entries of a ``kind`` layout as offsets into its task's
    feature row (:class:`_TaskRow` for 'enhanced' and 'agent_specific'; for 'plain' the row
    ``[normalised (x, y, z, I) of every UAV (4 N), BS / d_max (3)]``)."""
    agent = torch.arange(n, device=device).unsqueeze(-1)  # [N, 1]
    others = _other_indices(n, device)  # [N, N-1]
    four = torch.arange(4, device=device)
    three = torch.arange(3, device=device).expand(n, 3)
    row = _TaskRow.of(n)
    parts: tuple[Tensor, ...]
    if kind == "plain":
        parts = (4 * agent + four, (4 * others.unsqueeze(-1) + four).flatten(1), 4 * n + three)
    elif kind == "enhanced":  # EnhancedLayout order: own, I_i, (d_ji, I_j) interleaved, x'y'z'
        interleaved = torch.stack((row.pairs + n * agent + others, 4 * others + 3), dim=-1)
        parts = (
            row.own + 4 * agent + four,
            4 * agent + 3,
            interleaved.flatten(1),
            row.reference + three,
        )
    else:  # StateLayout order: every UAV and the reference (EP), own, d_ji
        environment = torch.arange(StateLayout(n).environment_size, device=device)
        parts = (
            environment.expand(n, -1),
            row.own + 4 * agent + four,
            row.pairs + n * agent + others,
        )
    return torch.cat(parts, dim=-1).flatten()


def _gather(rows: Tensor, kind: str, n: int) -> Tensor:
    """``[B, F]`` task rows -> ``[B, N, K]`` per-agent features of ``kind``: one index copy that
    writes each output entry once (~2x faster on CPU than concatenating strided pieces)."""
    index = _gather_index(kind, n, rows.device)
    return rows.index_select(-1, index).view(rows.shape[0], n, -1)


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
    n = weights.shape[-1]
    if kind == "plain":
        bs = bs_position / scenario.bs_distance_range_m[1]
        per_uav = _per_uav(positions, weights, scenario).flatten(start_dim=-2)
        return _gather(torch.cat((per_uav, bs), dim=-1), kind, n)
    if kind != "enhanced":
        raise ValueError(f"observation must be 'enhanced' or 'plain', got {kind!r}")
    geo = geometry(positions, bs_position, scenario) if geo is None else geo
    return _gather(_task_rows(positions, weights, geo, scenario), kind, n)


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
    if kind == "agent_specific":
        return _gather(_task_rows(positions, weights, geo, scenario), kind, n)
    if kind != "ep":
        raise ValueError(f"global_state must be 'agent_specific', 'ep' or 'fp', got {kind!r}")
    reference = _normalised_box_coordinates(geo.reference, scenario)
    environment = torch.cat(
        (_per_uav(positions, weights, scenario).flatten(start_dim=-2), reference), dim=-1
    )  # [B, 4N + 3]
    return environment.unsqueeze(-2).expand(batch, n, -1)


def observation_and_state(
    observation: ObservationKind,
    state: GlobalStateKind,
    positions: Tensor,
    weights: Tensor,
    bs_position: Tensor,
    geo: Geometry,
    scenario: Scenario,
) -> tuple[Tensor, Tensor]:
    """:func:`observe` and :func:`global_state` together, ``([B, N, O], [B, N, S])``: the
    enhanced observation and the agent-specific state gather from one set of task rows."""
    n = weights.shape[-1]
    if observation == "enhanced" and state == "agent_specific":
        rows = _task_rows(positions, weights, geo, scenario)
        return _gather(rows, observation, n), _gather(rows, state, n)
    obs = observe(observation, positions, weights, bs_position, scenario, geo)
    return obs, global_state(state, obs, positions, weights, geo, scenario)


class RewardTerms(NamedTuple):
    """The reward terms before weighting (paper Eq. 13-14), normalised to about [0, 1]."""

    transmission: Tensor
    """``[B]`` shared r_TR = G / N."""
    height: Tensor
    """``[B, N]`` r_H_i = z_i / H_max."""
    energy: Tensor
    """``[B, N]`` r_EC_i = -E_i / E_ref."""
    to_bs: Tensor
    """``[B, N]`` r_U2B_i = -d_ir / D_U2B."""
    cohesion: Tensor
    """``[B, N]`` r_U2U_i = -(sum_j d_ji + d_io) / kappa."""
    violations: Tensor
    """``[B, N]`` number of other UAVs closer than d_min to UAV i."""


Scale = float | Tensor
"""A reward coefficient: a float, every task alike, or ``[B, 1]``, each task its own (R runs
of one batch with their own :class:`RewardConfig`, :func:`per_task`)."""


class RewardNorms(NamedTuple):
    """The reward's normalisation scales (:class:`RewardConfig`'s factors applied)."""

    energy_j: Scale
    """``E_ref`` [J] of r_EC."""
    to_bs_m: Scale
    """``D_U2B`` [m] of r_U2B."""
    cohesion_m: Scale
    """``kappa`` [m] of r_U2U."""


def reward_norms(config: RewardConfig, scenario: Scenario, energy_base_j: float) -> RewardNorms:
    """The scales of ``config`` in ``scenario``: ``E_ref = energy_scale x energy_base_j`` (the
    energy of flying the box's diagonal and climb [J]), ``D_U2B = to_bs_scale x D_box``,
    ``kappa = cohesion_scale x N D_box``."""
    diagonal = scenario.box_diagonal_m
    return RewardNorms(
        energy_j=config.energy_scale * energy_base_j,
        to_bs_m=config.to_bs_scale * diagonal,
        cohesion_m=config.cohesion_scale * scenario.num_uavs * diagonal,
    )


class RewardWeights(NamedTuple):
    """The weights of Eq. 14 and the d_min penalty (:class:`RewardConfig`)."""

    transmission: Scale
    """w1 of r_TR."""
    height: Scale
    """w2 of r_H."""
    energy: Scale
    """w3 of r_EC."""
    to_bs: Scale
    """w4 of r_U2B."""
    cohesion: Scale
    """w5 of r_U2U."""
    violation: Scale
    """The penalty per UAV closer than d_min."""


def reward_weights(config: RewardConfig) -> RewardWeights:
    """``config``'s weights and penalty (:attr:`RewardConfig.vector_weights`)."""
    return RewardWeights(*config.vector_weights)


CoefficientsT = TypeVar("CoefficientsT", RewardNorms, RewardWeights)
""":class:`RewardNorms` or :class:`RewardWeights`."""


def per_task(runs: Sequence[CoefficientsT], tasks_per_run: int, like: Tensor) -> CoefficientsT:
    """The coefficients of R runs whose tasks lie run-major in one batch, ``tasks_per_run``
    consecutive tasks each: one the runs share stays a float (the arithmetic of a run alone),
    one they do not is ``[R tasks_per_run, 1]`` in ``like``'s dtype and device (each task's
    product then rounds as its run's alone does)."""

    def column(values: tuple[Scale, ...]) -> Scale:
        if len(set(values)) == 1:
            return values[0]
        per_run = torch.tensor(values, dtype=like.dtype, device=like.device)
        return per_run.repeat_interleave(tasks_per_run).unsqueeze(-1)

    return type(runs[0])(*(column(values) for values in zip(*runs, strict=True)))


def reward_terms(
    gain: Tensor,
    positions: Tensor,
    energy_j: Tensor,
    geo: Geometry,
    scenario: Scenario,
    norms: RewardNorms,
) -> RewardTerms:
    """Normalised reward terms of every agent.

    Args:
        gain: ``[B]`` linear array gain toward the BS.
        positions: ``[B, N, 3]`` positions flown to [m].
        energy_j: ``[B, N]`` flight energy of each UAV [J].
        geo: :func:`geometry` of the new formation.
        norms: the terms' scales (:func:`reward_norms`; ``energy_j`` with a conditioned
            preference applied, :class:`PreferenceConfig`), floats or ``[B, 1]`` per task.
    """
    n = positions.shape[-2]
    threshold = scenario.d_min_m - SEPARATION_TOLERANCE_M
    # Compared straight into the float dtype (a bool tensor's sum converts it to int64 first,
    # ~3x slower); the diagonal (d_ii = 0) counts whenever 0 < threshold: taken back out.
    too_close = torch.lt(geo.pairwise, threshold, out=torch.empty_like(geo.pairwise))
    violations = too_close.sum(dim=-1) - float(threshold > 0)
    return RewardTerms(
        transmission=gain / n,
        height=positions[..., 2] / scenario.h_max_m,
        energy=-energy_j / norms.energy_j,
        to_bs=-geo.to_reference / norms.to_bs_m,
        cohesion=-(geo.pairwise.sum(dim=-1) + geo.to_origin) / norms.cohesion_m,
        violations=violations,
    )


REWARD_VECTOR: tuple[str, ...] = RewardTerms._fields
"""Components of the per-agent reward vector (:func:`reward_vector`), every one to maximise:
the :class:`RewardTerms` in order, ``violations`` negated."""

OBJECTIVES: tuple[str, ...] = ("rate_bps", "total_energy_j")
"""The two physical objectives of a task (paper Sec. 3, UCBMOP): the transmission rate R_T
[bit/s], to maximise, and the swarm's flight energy E_total [J], to minimise."""


def reward_vector(terms: RewardTerms) -> Tensor:
    """``[B, N, 6]`` per-agent reward vector (:data:`REWARD_VECTOR`): r_TR, r_H, r_EC, r_U2B,
    r_U2U and minus the violations; its dot product with :meth:`RewardConfig.vector_weights`
    is :func:`total_reward` (to the rounding of the summation order)."""
    per_agent = terms.height
    return torch.stack(
        (
            terms.transmission.unsqueeze(-1).expand_as(per_agent),
            terms.height,
            terms.energy,
            terms.to_bs,
            terms.cohesion,
            -terms.violations,
        ),
        dim=-1,
    )


def total_reward(terms: RewardTerms, weights: RewardWeights) -> Tensor:
    """``[B, N]`` per-agent reward (paper Eq. 14) minus the d_min penalty (``weights``:
    :func:`reward_weights`, floats or ``[B, 1]`` per task)."""
    return (
        weights.transmission * terms.transmission.unsqueeze(-1)
        + weights.height * terms.height
        + weights.energy * terms.energy
        + weights.to_bs * terms.to_bs
        + weights.cohesion * terms.cohesion
        - weights.violation * terms.violations
    )
