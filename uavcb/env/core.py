"""The batched UVAA Markov game (paper Sec. 4.1) on torch, for B tasks of N UAVs at once.

One episode is one time slot, i.e. one task: N UAVs hover at start positions with start
excitation weights, a BS stands on the ground far away; every agent picks where to fly and its
excitation weight, the swarm flies there (paper Eq. 9 flight rule) and beamforms to the BS.

Reset semantics: :meth:`UVAAEnv.reset` starts B new tasks, sampled from the scenario's task
distribution or given explicitly as a :class:`Task`; :meth:`UVAAEnv.step` plays the single
slot of every task and returns ``done = True`` for all of them, together with the observation
of the new formation toward the same BS (what the next leg of a mission starts from, see
:meth:`UVAAEnv.next_leg`). Stepping twice without a reset is an error.

Shapes: ``B = num_envs`` tasks, ``N = num_agents`` UAVs; actions ``[B, N, 4]`` in ``[0, 1]``,
mapped to ``(x, y, z, I)`` by :class:`~uavcb.env.actions.ActionMap`: affinely onto
``[-L/2, L/2]^2 x [H_min, H_max] x [0, 1]`` (``absolute``, the paper's) or as a move of at most
``displacement_range_m`` per axis from the start (``displacement``, 0.5 = stay).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, NamedTuple, cast, get_args

import torch
from torch import Tensor

from uavcb.env import features, hover, safety
from uavcb.env.actions import ACTION_MODES, ActionMap, ActionMode
from uavcb.env.features import (
    OBSERVATION_FRAMES,
    GlobalStateKind,
    ObservationFrame,
    ObservationKind,
    PreferenceConfig,
    RewardConfig,
)
from uavcb.env.safety import SafetyConfig
from uavcb.physics.array import array_gain, direction_to, pairwise_distances
from uavcb.physics.channel import elevation_angle_deg, transmission_rate
from uavcb.physics.energy import flight_energy
from uavcb.scenario import Scenario
from uavcb.validation import check_choice, check_positive

__all__ = ["ACTION_DIM", "EnvConfig", "Task", "Observation", "StepResult", "UVAAEnv"]

ACTION_DIM = 4
"""Per-agent action (x, y, z, I), each in [0, 1]."""

_MAX_RESAMPLING_ROUNDS = 1000

InitialWeights = Literal["uniform", "ones"]
"""Excitation weights of a sampled task's start (:attr:`EnvConfig.initial_weights`)."""


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """What the agents observe and how they are rewarded."""

    observation: str = "enhanced"
    """Local observation: 'enhanced' (paper Eq. 10) or 'plain' (Cartesian, ablation)."""
    observation_frame: str = "bs"
    """Point the enhanced observation's angles (theta_i, phi_i) look at: 'bs' (the target BS,
    paper Sec. 4.1's Eq. 10 with d_i replaced by the distance to the reference point) or
    'reference' (the reference point replaces the BS in every feature, the
    observation-enhancement paragraph of Sec. 4.2); d_i is measured to the reference point in
    both (docs/assumptions.md)."""
    action_mode: str = "absolute"
    """'absolute' (paper Eq. 11: (x, y, z) mapped onto the flight box) or 'displacement' (a move
    of at most ``displacement_range_m`` per axis, 0.5 = stay), :mod:`uavcb.env.actions`."""
    displacement_range_m: float = 5.0
    """Largest move per axis R [m] of the displacement mode (unused by 'absolute')."""
    weight_exponent: float = 1.0
    """Exponent q >= 1 of the weight map ``I = 1 - (1 - w)^q`` (1 = the paper's I = w; larger =
    full excitation the broad top of the map, :mod:`uavcb.env.actions`)."""
    displacement_exponent: float = 1.0
    """Exponent p >= 1 of the displacement map ``move = R sign(u) |u|^p``, ``u = 2 a - 1``
    (1 = linear; larger = finer near stay, :mod:`uavcb.env.actions`)."""
    global_state: str = "agent_specific"
    """Critic input: 'agent_specific' (HATRPO-UCB), 'ep' (environment-provided) or 'fp'."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and penalty."""
    preference: PreferenceConfig = field(default_factory=PreferenceConfig)
    """A per-task energy preference the agents observe (off by default: the paper's reward)."""
    initial_weights: str = "uniform"
    """Excitation weights at a sampled task's start: 'uniform' (U[0, 1] per UAV) or 'ones'
    (assumption)."""
    check_actions: bool = True
    """Raise ValueError on non-finite actions (one host sync per step; off for speed)."""
    enforce_separation: bool = False
    """Project the decided targets onto C5 before the flight (:mod:`uavcb.env.safety`); off =
    the paper's d_min penalty only. Deployment results turn it on."""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    """The projection's margin, iterations, tie-breaking and box clipping."""
    hover_error: str = "sampled"
    """How a step scores the scenario's hover error (``position_error_std_m`` > 0): 'sampled'
    (one Gaussian draw per UAV from the env's generator, what training sees) or 'expected' (the
    closed-form expected gain, what deployed evaluation reports), :mod:`uavcb.env.hover`."""

    def __post_init__(self) -> None:
        # Plain ``str`` fields checked here, not ``Literal``: OmegaConf < 2.4 (hydra's pin)
        # rejects ``Literal`` annotations of structured configs.
        check_choice(self, "observation", get_args(ObservationKind))
        check_choice(self, "global_state", get_args(GlobalStateKind))
        check_choice(self, "initial_weights", get_args(InitialWeights))
        check_choice(self, "observation_frame", OBSERVATION_FRAMES)
        check_choice(self, "action_mode", ACTION_MODES)
        check_choice(self, "hover_error", hover.HOVER_ERRORS)
        check_positive(self, "displacement_range_m", "displacement_exponent", "weight_exponent")
        for name in ("displacement_exponent", "weight_exponent"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.observation == "plain" and self.observation_frame != "bs":
            raise ValueError(
                "observation_frame='reference' applies to the enhanced observation; the plain "
                "one has no angles (use observation='enhanced')"
            )

    @property
    def observation_kind(self) -> ObservationKind:
        """:attr:`observation`, validated, as its literal type."""
        return cast(ObservationKind, self.observation)

    @property
    def global_state_kind(self) -> GlobalStateKind:
        """:attr:`global_state`, validated, as its literal type."""
        return cast(GlobalStateKind, self.global_state)

    @property
    def frame(self) -> ObservationFrame:
        """:attr:`observation_frame`, validated, as its literal type."""
        return cast(ObservationFrame, self.observation_frame)

    def action_map(self, scenario: Scenario) -> ActionMap:
        """The map from actions to targets of this config on ``scenario``."""
        return ActionMap(
            scenario,
            cast(ActionMode, self.action_mode),
            self.displacement_range_m,
            self.displacement_exponent,
            self.weight_exponent,
        )


class Task(NamedTuple):
    """B explicit tasks (metres)."""

    start_positions: Tensor
    """``[B, N, 3]`` (or ``[N, 3]`` for all tasks) UAV positions at the start [m]."""
    start_weights: Tensor
    """``[B, N]`` (or ``[N]``) excitation weights at the start."""
    bs_position: Tensor
    """``[B, 3]`` (or ``[3]``) ground BS position [m]."""
    energy_scale: Tensor | None = None
    """``[B]`` (or ``[]``) energy preference s: the reward's E_ref is ``s`` times the env's. A
    conditioned env (:class:`~uavcb.env.features.PreferenceConfig`) also observes it; an
    unconditioned one applies it to the reward unobserved. ``None``: 1 for an unconditioned
    env, the preference range's centre for a conditioned one."""

    @staticmethod
    def concatenate(parts: Sequence[Task]) -> Task:
        """The tasks of ``parts`` one after the other (a batch of several runs' tasks)."""
        scales = [part.energy_scale for part in parts if part.energy_scale is not None]
        return Task(
            torch.cat([part.start_positions for part in parts]),
            torch.cat([part.start_weights for part in parts]),
            torch.cat([part.bs_position for part in parts]),
            torch.cat(scales) if len(scales) == len(parts) else None,
        )

    def map(self, function: Callable[[Tensor], Tensor]) -> Task:
        """The tasks with ``function`` applied to every tensor (e.g. a slice, a dtype)."""
        scale = self.energy_scale
        return Task(
            function(self.start_positions),
            function(self.start_weights),
            function(self.bs_position),
            None if scale is None else function(scale),
        )


class Observation(NamedTuple):
    """What the agents and critics see."""

    obs: Tensor
    """``[B, N, O]`` local observations."""
    state: Tensor
    """``[B, N, S]`` per-agent global states."""


class StepResult:
    """Outcome of the slot.

    The observations of the new formation (what a next leg would start from; terminal for the
    one-slot game) are computed on first access of ``obs`` / ``state`` only, which roughly
    halves the cost of a step for callers that never read them. Unpacks like a tuple
    ``obs, state, reward, done, info``.
    """

    __slots__ = ("reward", "done", "info", "_observe", "_observation")

    def __init__(
        self,
        reward: Tensor,
        done: Tensor,
        info: dict[str, Tensor],
        observe: Callable[[], Observation],
    ) -> None:
        self.reward = reward
        """``[B, N]`` per-agent rewards (paper Eq. 14)."""
        self.done = done
        """``[B]`` bool, all True (one slot per episode)."""
        self.info = info
        """Physical outcome per task (see :meth:`UVAAEnv.step`)."""
        self._observe = observe
        self._observation: Observation | None = None

    @property
    def observation(self) -> Observation:
        """Observations and global states of the new formation toward the same BS."""
        if self._observation is None:
            self._observation = self._observe()
        return self._observation

    @property
    def obs(self) -> Tensor:
        """``[B, N, O]`` observations of the new formation."""
        return self.observation.obs

    @property
    def state(self) -> Tensor:
        """``[B, N, S]`` global states of the new formation."""
        return self.observation.state

    def __iter__(self) -> Iterator[Any]:
        return iter((self.obs, self.state, self.reward, self.done, self.info))


def _per_task_row(weight: features.Scale) -> features.Scale:
    """A reward coefficient for ``[B]`` tensors: ``[B, 1]`` -> ``[B]``, a float as it is."""
    return weight if isinstance(weight, float | int) else weight.squeeze(-1)


class UVAAEnv:
    """Vectorised UVAA collaborative-beamforming game on one device.

    Args:
        scenario: physical scenario; ``None`` = the paper's.
        num_envs: number B of tasks simulated at once.
        device: torch device of every tensor.
        seed: seed of the env's ``torch.Generator`` (task sampling); ``None`` = nondeterministic.
        dtype: floating dtype of every tensor.
        config: observation, global state and reward; ``None`` = HATRPO-UCB's.
    """

    def __init__(
        self,
        scenario: Scenario | None = None,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
        config: EnvConfig | None = None,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be a floating dtype, got {dtype}")
        self.scenario = Scenario() if scenario is None else scenario
        self.config = EnvConfig() if config is None else config
        self.num_envs = num_envs
        self.num_agents = self.scenario.num_uavs
        self.device = torch.device(device)
        self.dtype = dtype
        self.generator = torch.Generator(device=self.device)
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(seed)
        preference = self.config.preference.size
        self.observation_dim = (
            features.observation_dim(self.config.observation_kind, self.num_agents) + preference
        )
        self.state_dim = (
            features.state_dim(
                self.config.global_state_kind, self.config.observation_kind, self.num_agents
            )
            + preference
        )
        self._flight = self.scenario.uav.flight_kwargs()
        low = self._tensor(self.scenario.box_low)
        high = self._tensor(self.scenario.box_high)
        self._box_low, self._box_span = low, high - low
        self.action_map = self.config.action_map(self.scenario)
        self.energy_base_j = float(flight_energy(low, high, **self._flight).energy_j)
        """The energy of flying the box's horizontal diagonal and climb [J]: ``E_ref`` at
        ``reward.energy_scale = 1``."""
        self.reward_norms = features.reward_norms(
            self.config.reward, self.scenario, self.energy_base_j
        )
        """The reward's scales: every task's, or ``[B, 1]`` per task
        (:meth:`~uavcb.env.core.UVAAEnv.set_run_rewards`)."""
        self.reward_weights = features.reward_weights(self.config.reward)
        """The reward's weights and d_min penalty, alike (every task's, or ``[B, 1]``)."""
        self._task: Task | None = None
        self._stepped = True

    def set_run_rewards(self, rewards: Sequence[features.RewardConfig]) -> None:
        """Score the tasks of R runs (``num_envs / R`` consecutive tasks each, run-major) each
        with its own run's reward, ``rewards[r]`` (weights, penalty and scales; the env's
        ``config.reward`` no longer applies): the runs of one batch
        (:func:`uavcb.runs.loop.train_runs`). A run's reward is what an env of its own reward
        gives it, bit for bit.

        Raises:
            ValueError: R does not divide ``num_envs``.
        """
        runs = len(rewards)
        if runs < 1 or self.num_envs % runs:
            raise ValueError(f"{runs} runs cannot share {self.num_envs} tasks equally")
        tasks = self.num_envs // runs
        self.reward_norms = features.per_task(
            [features.reward_norms(r, self.scenario, self.energy_base_j) for r in rewards],
            tasks,
            self._box_low,
        )
        self.reward_weights = features.per_task(
            [features.reward_weights(r) for r in rewards], tasks, self._box_low
        )

    # ------------------------------------------------------------------ tasks
    def _tensor(self, value: object) -> Tensor:
        return torch.as_tensor(value, dtype=self.dtype, device=self.device)

    def _uniform(self, *shape: int) -> Tensor:
        return torch.rand(shape, generator=self.generator, dtype=self.dtype, device=self.device)

    def sample_positions(self, batch: int) -> Tensor:
        """``[batch, N, 3]`` positions uniform in the flight box with every pair >= d_min apart.

        Rejection sampling: the later UAV of each violating pair is redrawn until none is left
        (a round or two at the paper's density).
        """
        n = self.num_agents
        positions = self._box_low + self._box_span * self._uniform(batch, n, 3)
        later = torch.ones(n, n, dtype=torch.bool, device=self.device).tril(diagonal=-1)
        pending = torch.arange(batch, device=self.device)  # tasks still to check
        for _ in range(_MAX_RESAMPLING_ROUNDS):
            too_close = pairwise_distances(positions[pending]) < self.scenario.d_min_m
            redraw = (too_close & later).any(dim=-1)  # [pending, N]: later UAV of a bad pair
            violating = redraw.any(dim=-1)
            if not bool(violating.any()):
                return positions
            pending, redraw = pending[violating], redraw[violating]
            fresh = self._box_low + self._box_span * self._uniform(len(pending), n, 3)
            positions[pending] = torch.where(redraw.unsqueeze(-1), fresh, positions[pending])
        raise RuntimeError(
            f"could not place {n} UAVs at least d_min_m={self.scenario.d_min_m} apart "
            f"in {_MAX_RESAMPLING_ROUNDS} rounds; lower num_uavs or d_min_m"
        )

    def sample_bs_positions(self, batch: int) -> Tensor:
        """``[batch, 3]`` ground BS positions: distance and azimuth uniform in their ranges."""
        d_low, d_high = self.scenario.bs_distance_range_m
        a_low, a_high = self.scenario.bs_azimuth_range_rad
        distance = d_low + (d_high - d_low) * self._uniform(batch)
        azimuth = a_low + (a_high - a_low) * self._uniform(batch)
        return torch.stack(
            (
                distance * torch.cos(azimuth),
                distance * torch.sin(azimuth),
                torch.zeros_like(distance),
            ),
            dim=-1,
        )

    def sample_tasks(self, batch: int | None = None) -> Task:
        """B tasks from the scenario's task distribution (start, weights, BS) and, conditioned,
        their energy preference (log-uniform in the range, drawn last)."""
        batch = self.num_envs if batch is None else batch
        positions = self.sample_positions(batch)
        if self.config.initial_weights == "uniform":
            weights = self._uniform(batch, self.num_agents)
        else:
            weights = torch.ones(batch, self.num_agents, dtype=self.dtype, device=self.device)
        bs_position = self.sample_bs_positions(batch)
        if not self.config.preference.conditioned:
            return Task(positions, weights, bs_position)
        low, high = (math.log(v) for v in self.config.preference.energy_scale_range)
        energy_scale = torch.exp(low + (high - low) * self._uniform(batch))
        return Task(positions, weights, bs_position, energy_scale)

    def _validated(self, task: Task) -> Task:
        b, n = self.num_envs, self.num_agents
        expected = {
            "start_positions": (b, n, 3),
            "start_weights": (b, n),
            "bs_position": (b, 3),
            "energy_scale": (b,),
        }
        preference = self.config.preference
        if task.energy_scale is None and preference.conditioned:
            task = task._replace(energy_scale=torch.tensor(preference.centre))
        tensors: dict[str, Tensor] = {}
        for name, value in zip(Task._fields, task, strict=True):
            if value is None:
                continue
            value = self._tensor(value)
            shape = expected[name]
            if value.shape == shape[1:]:
                value = value.expand(shape)
            if value.shape != shape:
                raise ValueError(
                    f"task {name} must have shape {shape} or {shape[1:]}, got {tuple(value.shape)}"
                )
            if not bool(torch.isfinite(value).all()):
                raise ValueError(f"task {name} must be finite")
            tensors[name] = value
        positions, weights = tensors["start_positions"], tensors["start_weights"]
        energy_scale = tensors.get("energy_scale")
        slack = 4 * torch.finfo(self.dtype).eps * max(abs(v) for v in self.scenario.box_high)
        if not bool(
            (
                (positions >= self._box_low - slack)
                & (positions <= self._box_low + self._box_span + slack)
            ).all()
        ):
            raise ValueError(
                f"task start_positions must lie in the flight box "
                f"{self.scenario.box_low}..{self.scenario.box_high}"
            )
        if not bool(((weights >= 0) & (weights <= 1)).all()):
            raise ValueError("task start_weights must lie in [0, 1]")
        if energy_scale is not None and not bool((energy_scale > 0).all()):
            raise ValueError("task energy_scale must be > 0")
        return Task(**tensors)

    # ------------------------------------------------------------------ game
    def observe(
        self,
        positions: Tensor,
        weights: Tensor,
        bs_position: Tensor,
        geo: features.Geometry | None = None,
        energy_scale: Tensor | None = None,
    ) -> Observation:
        """Observations and global states of formations toward their BS (tensors ``[B, ...]``);
        a conditioned env appends the tasks' ``[B]`` preferences ``energy_scale`` as
        ``log_4(s)`` to both (:meth:`reset` and :meth:`step` pass the current tasks'); an
        unconditioned one observes no preference (a task's scales only its reward)."""
        if geo is None:
            geo = features.geometry(positions, bs_position, self.scenario, self.config.frame)
        obs, state = features.observation_and_state(
            self.config.observation_kind,
            self.config.global_state_kind,
            positions,
            weights,
            bs_position,
            geo,
            self.scenario,
        )
        if not self.config.preference.conditioned:
            return Observation(obs, state)
        if energy_scale is None:
            raise ValueError("a conditioned env observes with the tasks' energy_scale")
        feature = features.preference_feature(energy_scale)[:, None, None]
        return Observation(
            torch.cat((obs, feature.expand(*obs.shape[:-1], 1)), dim=-1),
            torch.cat((state, feature.expand(*state.shape[:-1], 1)), dim=-1),
        )

    def reset(self, seed: int | None = None, task: Task | None = None) -> Observation:
        """Start B new tasks: sampled (``task=None``) or given. ``seed`` reseeds the generator."""
        if seed is not None:
            self.generator.manual_seed(seed)
        self._task = self.sample_tasks() if task is None else self._validated(task)
        self._stepped = False
        task = self._task
        return self.observe(
            task.start_positions, task.start_weights, task.bs_position, None, task.energy_scale
        )

    @property
    def task(self) -> Task:
        """The current tasks."""
        if self._task is None:
            raise RuntimeError("call reset() before using the environment")
        return self._task

    def actions_to_targets(self, actions: Tensor) -> tuple[Tensor, Tensor]:
        """Map ``[B, N, 4]`` actions in [0, 1] to target positions ``[B, N, 3]`` [m] and
        weights ``[B, N]`` from the current tasks' start (``action_map``)."""
        return self.action_map.targets(actions, self.task.start_positions)

    def targets_to_actions(self, targets: Tensor, weights: Tensor) -> Tensor:
        """``[B, N, 4]`` actions flying the current tasks' swarms to ``targets [B, N, 3]`` [m]
        with ``weights [B, N]`` (the inverse of :meth:`actions_to_targets`, clipped to [0, 1])."""
        return self.action_map.actions(targets, weights, self.task.start_positions)

    def step(self, actions: Tensor) -> StepResult:
        """Fly every swarm to its chosen formation and beamform to its BS.

        Args:
            actions: ``[B, N, 4]`` in [0, 1]; values outside are clipped (reported in
                ``info["clipped_fraction"]``).

        Returns:
            :class:`StepResult`; ``info`` holds, per task: ``rate_bps [B]``, ``gain [B]``
            (linear), ``energy_j [B, N]``, ``total_energy_j [B]``, ``flight_time_s [B, N]``,
            ``bs_distance_m [B]``, ``elevation_deg [B]``, ``min_distance_m [B]``,
            ``violated_pairs [B]``, ``position_m [B, N, 3]``, ``weight [B, N]``,
            ``clipped_fraction [B]``, each reward term before weighting under
            ``reward/<term>`` (see :class:`~uavcb.env.features.RewardTerms`), the same terms as
            one vector ``reward_vector [B, N, 6]`` (:func:`~uavcb.env.features.reward_vector`),
            the physical objectives ``objectives [B, 2]`` (rate [bit/s], swarm energy [J]:
            :data:`~uavcb.env.features.OBJECTIVES`) and the safety
            layer's :data:`~uavcb.env.safety.SAFETY_INFO` (``position_m`` are the flown targets:
            the decided ones, projected onto C5 when ``config.enforce_separation``). Under a
            hover error (``scenario.position_error_std_m > 0``) the gain, rate, reward and
            ``reward/transmission`` are those of :mod:`uavcb.env.hover` (a draw or the
            expectation, ``config.hover_error``); the positions stay the nominal targets.
        """
        task = self.task
        if self._stepped:
            raise RuntimeError("the slot was already played: call reset() or next_leg() first")
        expected = (self.num_envs, self.num_agents, ACTION_DIM)
        if tuple(actions.shape) != expected:
            raise ValueError(f"actions must have shape {expected}, got {tuple(actions.shape)}")
        actions = actions.to(device=self.device, dtype=self.dtype)
        if self.config.check_actions and not bool(torch.isfinite(actions).all()):
            raise ValueError("actions contain NaN or infinite values")
        clipped = actions.clamp(0.0, 1.0)
        clipped_fraction = (clipped != actions).to(self.dtype).mean(dim=(-1, -2))
        decided, weights = self.actions_to_targets(clipped)
        positions = decided
        if self.config.enforce_separation:
            positions = safety.separate(decided, self.scenario, self.config.safety)

        geo = features.geometry(positions, task.bs_position, self.scenario, self.config.frame)
        bs_theta, bs_phi, bs_distance = direction_to(geo.origin, task.bs_position)
        gain = array_gain(
            positions,
            weights,
            bs_theta,
            bs_phi,
            self.scenario.channel.wavelength,
            self.scenario.channel.efficiency,
            separation=geo.pairwise,
        )
        height = geo.origin[..., 2] - task.bs_position[..., 2]
        horizontal = torch.linalg.vector_norm(
            task.bs_position[..., :2] - geo.origin[..., :2], dim=-1
        )
        elevation = elevation_angle_deg(height, horizontal)
        rate = transmission_rate(
            bs_distance,
            elevation,
            gain * self.scenario.total_tx_power_w,
            **self.scenario.channel.rate_kwargs(),
        )
        flight = flight_energy(task.start_positions, positions, **self._flight)
        norms = self.reward_norms
        if task.energy_scale is not None:
            norms = norms._replace(energy_j=norms.energy_j * task.energy_scale.unsqueeze(-1))
        terms = features.reward_terms(gain, positions, flight.energy_j, geo, self.scenario, norms)
        reward = features.total_reward(terms, self.reward_weights)
        if self.scenario.position_error_std_m > 0:
            erring = hover.hover_gain(
                positions,
                weights,
                bs_theta,
                bs_phi,
                self.scenario,
                self.config.hover_error,
                self.generator,
            )
            reward, rate, gain = hover.with_gain(
                hover.Outcome(reward, rate, gain),
                erring,
                _per_task_row(self.reward_weights.transmission),
                self.num_agents,
                self.scenario.channel.bandwidth_hz,
            )
            terms = terms._replace(transmission=gain / self.num_agents)
        violated_pairs = terms.violations.sum(dim=-1) / 2
        separation = (
            safety.separation_info(
                task.start_positions,
                decided,
                positions,
                flight.energy_j,
                self.scenario.d_min_m,
                **self._flight,
            )
            if self.config.enforce_separation
            else safety.no_separation_info(violated_pairs)
        )

        info = {
            "rate_bps": rate,
            "gain": gain,
            "energy_j": flight.energy_j,
            "total_energy_j": flight.energy_j.sum(dim=-1),
            "flight_time_s": flight.time_s,
            "bs_distance_m": bs_distance,
            "elevation_deg": elevation,
            "min_distance_m": geo.to_others.amin(dim=(-1, -2)),
            "violated_pairs": violated_pairs,
            **separation,
            "position_m": positions,
            "weight": weights,
            "clipped_fraction": clipped_fraction,
            **{f"reward/{name}": value for name, value in terms._asdict().items()},
            "reward_vector": features.reward_vector(terms),
            "objectives": torch.stack((rate, flight.energy_j.sum(dim=-1)), dim=-1),
        }
        self._last_formation = (positions, weights)
        self._stepped = True
        done = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        return StepResult(
            reward,
            done,
            info,
            partial(self.observe, positions, weights, task.bs_position, geo, task.energy_scale),
        )

    def next_leg(self, bs_position: Tensor) -> Observation:
        """Start the next leg of a mission: from the formation just flown, toward a new BS."""
        if not self._stepped or self._task is None:
            raise RuntimeError("next_leg() needs a played slot: call step() first")
        positions, weights = self._last_formation
        return self.reset(task=Task(positions, weights, bs_position, self._task.energy_scale))
