"""The evaluation protocol: the two-BS mission (paper Table III), the fixed task set, latency.

* Mission: from the mission's seeded start, the swarm serves BS 1, then flies from that
  formation to serve BS 2 (:mod:`uavcb.env.missions`); per leg the rate [bit/s], the total
  flight energy [J], the array gain, d_min violations and flight time.
* Task set: deterministic actions on the run's fixed seeded evaluation tasks (``run-eval``).
* Deployment: every decision is flown through the C5 safety layer (:mod:`uavcb.env.safety`,
  :meth:`~uavcb.runs.policy.DeterministicPolicy.make_env`), under the hover error's closed-form
  expectation (:mod:`uavcb.env.hover`); the reports give the violating pairs
  of the decision before it and of the flown formation after it, and the energy it added.
* Decision latency: wall time of one deterministic forward pass for one task and per task in a
  batch [ms].
* Mission formations: the formation a policy flies on each leg (positions, weights, the BS),
  which the physical studies (phase errors, synchronisation energy, beam patterns) examine.

Every policy comes from :func:`uavcb.runs.policy.load_policy`; geometric baselines (LAA, RAA)
fly to their formation, slots assigned by minimum energy, and keep it for later legs (the
paper's "/"); stay keeps the start positions. The report of a policy's mission and task set is
printed beside LAA's and stay's (:data:`COMPARED_BASELINES`, on the same task set), and several
policies' reports side by side (:func:`format_evaluation`).

Scoring, the one protocol (:mod:`uavcb.runs.scoring`: named task sets and protocols):

* :func:`score` scores any decision rule (a run, a baseline, an optimiser's decisions as
  :class:`Replay`, any callable observations -> actions) on a task set under the ``deployed``
  protocol: reward, its difference to stay on the same tasks, rate, energy, gain, violations
  decided and flown, latency; ``uavcb evaluate``'s task-set table and ``summary.json``'s
  ``deployed_eval`` are its numbers;
* :func:`deploy` flies one deterministic slot of every task in the policy's deployed env (the
  C5 safety layer on) and returns the env's step (reward, ``info`` metrics);
* :func:`policy_decisions` (and :func:`baseline_decisions`, :func:`run_decisions`) gives a
  policy's absolute actions on the tasks before and after the safety layer
  (:meth:`~uavcb.runs.policy.DeterministicPolicy.deployed_actions`) with its latency: the
  decision variables an optimiser's objective scores (:mod:`uavcb.optimise`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from numpy.typing import NDArray
from torch import Tensor

from uavcb.env.core import Observation, StepResult, Task, UVAAEnv
from uavcb.env.missions import MISSIONS, PAPER_MISSION, Mission, run_mission
from uavcb.env.safety import SAFETY_INFO
from uavcb.physics import direction_to, elevation_angle_deg
from uavcb.registry import label_of
from uavcb.runs.config import TrainConfig, make_env, override
from uavcb.runs.policy import (
    FIXED_POLICIES,
    DeterministicPolicy,
    baseline_like,
    deployed_env,
    load_policy,
)
from uavcb.runs.scoring import PROTOCOLS, Act, score_tasks
from uavcb.scenario import Scenario
from uavcb.tables import Column, format_table
from uavcb.validation import InputError

__all__ = [
    "COMPARED_BASELINES",
    "Deployment",
    "MethodDecisions",
    "DEPLOYMENT_FIELDS",
    "baseline_decisions",
    "check_run_scenario",
    "deploy",
    "policy_decisions",
    "run_decisions",
    "LinkGeometry",
    "MissionFormation",
    "MissionTrace",
    "decision_latency_ms",
    "evaluate_formation",
    "evaluate_policy",
    "evaluate_run",
    "evaluate_sources",
    "format_evaluation",
    "link_geometry",
    "policy_label",
    "mission_formations",
    "mission_policy",
    "mission_trace",
    "mission_report",
    "EVALUATION_KEYS",
    "Replay",
    "score",
    "with_evaluation_overrides",
    "mission_with",
]

_FORMATION_DTYPE = torch.float64

Array = NDArray[np.float64]

COMPARED_BASELINES: tuple[str, ...] = ("laa", "stay")
"""Fixed baselines whose mission :func:`evaluate_policy` reports beside the policy's."""


def mission_report(infos: list[dict[str, Tensor]]) -> list[dict[str, float]]:
    """Per-leg physical outcome of a mission (task 0 of the env's batch), with the safety
    layer's :data:`~uavcb.env.safety.SAFETY_INFO` (``violated_pairs`` counts the flown
    formation, ``violated_pairs_decided`` the decision)."""
    return [
        {
            "leg": leg + 1,
            "rate_bps": float(info["rate_bps"][0]),
            "energy_j": float(info["total_energy_j"][0]),
            "gain": float(info["gain"][0]),
            "violated_pairs": float(info["violated_pairs"][0]),
            "min_distance_m": float(info["min_distance_m"][0]),
            "flight_time_s": float(info["flight_time_s"][0].max()),
            **{key: float(info[key][0]) for key in SAFETY_INFO},
        }
        for leg, info in enumerate(infos)
    ]


def evaluate_formation(
    name: str, scenario: Scenario | None = None, mission: Mission = PAPER_MISSION
) -> list[dict[str, float]]:
    """Mission report of a fixed baseline (``laa``, ``raa``, ``stay``), deployed, in float64."""
    return mission_trace(mission_policy(name, scenario), mission).legs


def decision_latency_ms(policy: Act, env: UVAAEnv, repeats: int = 50) -> dict[str, float]:
    """Deterministic decision time: one task alone, and per task within ``env``'s batch [ms]."""
    observation = env.reset()
    single = Observation(observation.obs[:1], observation.state[:1])

    def timed(obs: Observation) -> float:
        policy(obs)
        start = time.perf_counter()
        for _ in range(repeats):
            policy(obs)
        return (time.perf_counter() - start) / repeats * 1e3

    return {
        "latency_ms_single_task": timed(single),
        "latency_ms_per_task_batched": timed(observation) / env.num_envs,
    }


@dataclass(frozen=True)
class Replay:
    """Decisions made elsewhere (an optimiser's, a reference's) as a decision rule: the same
    absolute actions whatever is observed (:func:`score` flies them in the absolute mode)."""

    actions: Tensor
    """``[T, N, 4]`` absolute actions in [0, 1] of the T tasks they were decided for."""

    def __call__(self, observation: Observation) -> Tensor:
        """The actions, in the observation's dtype and device."""
        return self.actions.to(dtype=observation.obs.dtype, device=observation.obs.device)


def score(
    policy: Act,
    config: TrainConfig | None = None,
    tasks: Task | None = None,
    task_set: str = "run-eval",
    repeats: int = 50,
) -> dict[str, Any]:
    """The scoring protocol (:mod:`uavcb.runs.scoring`, ``deployed``) for any decision rule:
    a trained run's or a fixed baseline's :class:`~uavcb.runs.policy.DeterministicPolicy`, an
    optimiser's decisions (:class:`Replay`, on their ``tasks``), or any callable observations
    -> actions (parameter-free included).

    Args:
        policy: the decision rule; a callable that is not a ``DeterministicPolicy`` needs
            ``config``, a :class:`Replay` ``config`` and ``tasks``.
        config: the run config it acts in (scenario, observation, action mode, dtype, device,
            ``eval_tasks`` and ``eval_seed``); default the policy's own.
        tasks: the T tasks; default the config's ``run-eval`` task set (``eval_tasks`` from
            ``eval_seed``, as ``eval/*``).
        task_set: the name of ``tasks`` (:data:`~uavcb.runs.scoring.TASK_SETS`) in the report.
        repeats: forward passes timed for the latency (0: not timed).

    Returns:
        ``task_set``, ``protocol`` (``"deployed"``), :func:`~uavcb.runs.scoring.score_tasks`'s
        ``eval/*`` means (reward, ``vs_stay``, rate, energy, gain, violations decided and flown,
        safety energy) and :func:`decision_latency_ms` (unless ``repeats`` is 0).

    Raises:
        InputError: a callable without ``config``, a :class:`Replay` without ``tasks``.
    """
    if config is None:
        if not isinstance(policy, DeterministicPolicy):
            raise InputError("a callable policy needs the config it acts in (config=...)")
        config = policy.config
    deployed = replace(config, env=deployed_env(config.env))
    timed = repeats > 0 and not isinstance(policy, Replay)  # a replay's time is its optimiser's
    if isinstance(policy, Replay):
        if tasks is None:
            raise InputError("replayed decisions need the tasks they were decided for")
        deployed = replace(deployed, env=replace(deployed.env, action_mode="absolute"))
    if tasks is None:
        tasks = make_env(config, config.eval_tasks, seed=config.eval_seed).sample_tasks()
    env = make_env(deployed, tasks.start_positions.shape[0], seed=config.eval_seed)
    return {
        "task_set": task_set,
        "protocol": "deployed",
        **score_tasks(policy, env, tasks),
        **(decision_latency_ms(policy, env, repeats) if timed else {}),
    }


EVALUATION_KEYS: tuple[str, ...] = (
    "scenario.position_error_std_m",
    "scenario.position_sync",
    "scenario.bs_distance_range_m",
    "scenario.bs_azimuth_range_rad",
    "eval_tasks",
    "eval_seed",
)
"""Keys ``uavcb evaluate`` may change of every scored policy's config (the hover error and its
loop, the BS distribution of the task set, its size and seed); ``mission.<field>`` changes the
mission (e.g. ``mission.bs_positions_m=[[3000,0,0],[0,3000,0]]``)."""


def with_evaluation_overrides(
    policy: DeterministicPolicy, overrides: Sequence[str]
) -> DeterministicPolicy:
    """``policy`` scored under other values of :data:`EVALUATION_KEYS` (what it decides is
    unchanged: its learner is kept).

    Raises:
        InputError: a key outside :data:`EVALUATION_KEYS`, or a bad value (naming the key).
    """
    unknown = [item for item in overrides if item.partition("=")[0] not in EVALUATION_KEYS]
    if unknown:
        raise InputError(
            f"uavcb evaluate cannot change {', '.join(unknown)}; it changes "
            f"{', '.join(EVALUATION_KEYS)}, {PREFERENCE_KEY} and mission.<field>"
        )
    return replace(policy, config=override(policy.config, overrides))


PREFERENCE_KEY = "preference.energy_scale"
"""``uavcb evaluate ... preference.energy_scale=S``: every policy scored at energy preference S."""


def at_preference(policy: DeterministicPolicy, energy_scale: float) -> DeterministicPolicy:
    """``policy`` scored with the energy preference s = ``energy_scale`` (the reward's energy
    reference is s E_ref): a preference-conditioned policy is told s (its preference range the
    one point s, relative to its own ``reward.energy_scale``), any other is scored with
    ``reward.energy_scale = s`` (the scalarisation a specialist of s trains with). What it
    decides otherwise is unchanged (its learner is kept).

    Raises:
        InputError: ``energy_scale`` not a finite number > 0.
    """
    if not (math.isfinite(energy_scale) and energy_scale > 0):
        raise InputError(f"{PREFERENCE_KEY} must be a finite number > 0, got {energy_scale!r}")
    env = policy.config.env
    if env.preference.conditioned:
        scale = energy_scale / env.reward.energy_scale
        env = replace(env, preference=replace(env.preference, energy_scale_range=(scale, scale)))
    else:
        env = replace(env, reward=replace(env.reward, energy_scale=energy_scale))
    return replace(policy, config=replace(policy.config, env=env))


def scored_energy_scale(policy: DeterministicPolicy) -> float:
    """The energy preference s (of E_ref) ``policy`` is scored at: a conditioned policy's
    range's centre (one point after :func:`at_preference`), else its ``reward.energy_scale``."""
    env = policy.config.env
    centre = env.preference.centre if env.preference.conditioned else 1.0
    return centre * env.reward.energy_scale


def _preference(overrides: Sequence[str]) -> tuple[float | None, list[str]]:
    """The ``preference.energy_scale`` of ``overrides`` (``None`` if absent) and the others."""
    rest = [item for item in overrides if item.partition("=")[0] != PREFERENCE_KEY]
    values = [item.partition("=")[2] for item in overrides if item not in rest]
    if not values:
        return None, rest
    try:
        return float(values[-1]), rest
    except ValueError:
        raise InputError(f"{PREFERENCE_KEY} must be a number, got {values[-1]!r}") from None


def policy_label(policy: DeterministicPolicy) -> str:
    """The algorithm's display label, with the run directory's name for a trained run."""
    label = label_of(policy.algo)
    return label if policy.name == policy.algo else f"{label} [{Path(policy.name).name}]"


def evaluate_policy(
    policy: DeterministicPolicy, mission: Mission = PAPER_MISSION
) -> dict[str, Any]:
    """The whole protocol for a policy, deployed (C5 safety layer on, hover error expected):
    mission legs, its ``run-eval`` task set (:func:`score`: ``eval/*`` with ``vs_stay`` and the
    safety layer, latency), and the missions and task sets (the same tasks,
    :func:`~uavcb.runs.baseline_like`) of `COMPARED_BASELINES`."""
    config = policy.config
    scored = score(policy)
    return {
        "algo": config.algo,
        "label": policy_label(policy),
        "mission": mission.name,
        "legs": mission_trace(policy, mission).legs,
        "task_set": {key: value for key, value in scored.items() if key.startswith("eval/")},
        "task_set_name": scored["task_set"],
        "protocol": scored["protocol"],
        "eval_tasks": config.eval_tasks,
        **{key: value for key, value in scored.items() if key.startswith("latency_")},
        "references": {
            name: evaluate_formation(name, config.scenario, mission) for name in COMPARED_BASELINES
        },
        "reference_task_sets": {
            name: {
                key: value
                for key, value in score(baseline_like(name, config), repeats=0).items()
                if key.startswith("eval/")
            }
            for name in COMPARED_BASELINES
        },
    }


def _mission(name: str) -> Mission:
    if name not in MISSIONS:
        raise InputError(f"mission must be one of {sorted(MISSIONS)}, got {name!r}")
    return MISSIONS[name]


def evaluate_run(
    source: Path | str, mission_name: str = PAPER_MISSION.name, write: bool = True
) -> dict[str, Any]:
    """Evaluate a run directory, or a fixed baseline by name (``laa``, ``raa``, ``stay``).

    A run directory gets ``evaluation.json`` unless ``write`` is False.
    """
    return _recorded(source, load_policy(source), _mission(mission_name), write)


def _recorded(
    source: Path | str, policy: DeterministicPolicy, mission: Mission, write: bool = True
) -> dict[str, Any]:
    """:func:`evaluate_policy`, written to ``evaluation.json`` when ``source`` is a run
    directory (and ``write``)."""
    report = evaluate_policy(policy, mission)
    if write and Path(source).is_dir():
        (Path(source) / "evaluation.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def mission_with(mission: Mission, overrides: Sequence[str]) -> Mission:
    """``mission`` with ``field=value`` overrides (a YAML value each), renamed after them: a
    custom mission without code, e.g. ``bs_positions_m=[[3000,0,0],[0,3000,0]]``.

    Raises:
        InputError: an unknown field, or a value the mission rejects (naming the field).
    """
    fields = [item.name for item in dataclasses.fields(Mission) if item.name != "name"]
    changes: dict[str, Any] = {}
    for item in overrides:
        key, _, text = item.partition("=")
        if key not in fields:
            raise InputError(f"mission has no field {key!r}; its fields: {', '.join(fields)}")
        try:
            value = yaml.safe_load(text)
            if key == "bs_positions_m":
                value = tuple(tuple(float(x) for x in bs) for bs in value)
            changes[key] = value
        except (yaml.YAMLError, TypeError, ValueError) as error:
            raise InputError(f"mission.{key}: cannot read {text!r} ({error})") from error
    if not changes:
        return mission
    try:
        return replace(mission, name=f"{mission.name} ({', '.join(overrides)})", **changes)
    except (TypeError, ValueError) as error:
        raise InputError(f"mission: {error}") from error


def evaluate_sources(
    sources: Sequence[Path | str],
    mission_name: str = PAPER_MISSION.name,
    overrides: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """Evaluate several runs and fixed baselines side by side (``uavcb evaluate``), one report
    per source: a named baseline is scored in the scenario and on the task set of the first run
    among ``sources`` (:func:`~uavcb.runs.baseline_like`), so that every row is on the same
    tasks; with no run, in the paper scenario. ``overrides`` change the evaluation
    (:data:`EVALUATION_KEYS` of every policy, ``mission.<field>`` of the mission). Run
    directories get ``evaluation.json`` when nothing is overridden. ``preference.energy_scale=S``
    scores every policy at energy preference S (:func:`at_preference`).

    Raises:
        InputError: an unknown mission or key, a bad value, or a source that is neither a run
            nor a baseline.
    """
    mission_keys = [
        item.removeprefix("mission.") for item in overrides if item.startswith("mission.")
    ]
    preference, changes = _preference(
        [item for item in overrides if not item.startswith("mission.")]
    )
    mission = mission_with(_mission(mission_name), mission_keys)

    def scored(policy: DeterministicPolicy) -> DeterministicPolicy:
        policy = with_evaluation_overrides(policy, changes)
        env = policy.config.env
        if preference is not None:
            return at_preference(policy, preference)
        if env.preference.conditioned:  # told its range's centre, as its explicit tasks are
            return at_preference(policy, scored_energy_scale(policy))
        return policy

    runs = {str(s): scored(load_policy(s)) for s in sources if str(s) not in FIXED_POLICIES}
    first = next(iter(runs.values())) if runs else None

    def policy_of(source: str) -> DeterministicPolicy:
        if source in runs:
            return runs[source]
        if first is None:
            return scored(load_policy(source))
        # scored with the reward the first run is scored with (its energy preference)
        return at_preference(baseline_like(source, first.config), scored_energy_scale(first))

    write = not overrides
    return [_recorded(source, policy_of(str(source)), mission, write) for source in sources]


_LEG_COLUMNS = (
    Column("method", "method"),
    Column("leg", "leg"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".4e"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("gain", "gain", 1.0, ".3f"),
    Column("violations decided", "violated_pairs_decided", 1.0, ".0f"),
    Column("flown", "violated_pairs", 1.0, ".0f"),
    Column("safety energy (J)", "safety_energy_j", 1.0, ".3g"),
)


_TASK_SET_COLUMNS = (
    Column("method", "method"),
    Column("reward", "eval/reward", 1.0, ".3f"),
    Column("vs stay", "vs_stay", 1.0, "+.3f"),
    Column("rate (bit/s)", "eval/rate_bps", 1.0, ".4e"),
    Column("energy (J)", "eval/energy_j", 1.0, ".0f"),
    Column("gain", "eval/gain", 1.0, ".3f"),
    Column("violations decided", "eval/violations_decided", 1.0, ".2f"),
    Column("flown", "eval/violations", 1.0, ".2f"),
    Column("latency (us/task)", "latency_us", 1.0, ".2f"),
)


def format_evaluation(*reports: dict[str, Any]) -> str:
    """Reports of :func:`evaluate_policy` as text, side by side: every policy's mission legs,
    then the first report's references'; the task set's means (reward per agent, its difference
    to stay's on the same tasks, rate, energy per task, violations before and after the safety
    layer, decision latency per task in a batch)."""
    first = reports[0]
    shown = {r["label"] for r in reports}
    references = [name for name in first["references"] if label_of(name) not in shown]
    legs = [{"method": r["label"], **leg} for r in reports for leg in r["legs"]]
    for name in references:
        legs += [{"method": label_of(name), **leg} for leg in first["references"][name]]
    task_sets = [
        {
            "method": r["label"],
            **r["task_set"],
            "latency_us": r["latency_ms_per_task_batched"] * 1e3,
        }
        for r in reports
    ]
    task_sets += [
        {"method": label_of(name), **first["reference_task_sets"][name], "latency_us": math.nan}
        for name in references
    ]
    for row in task_sets:
        row["vs_stay"] = row["eval/vs_stay"]
    latency = ", ".join(f"{r['label']} {r['latency_ms_single_task']:.3f} ms" for r in reports)
    return "\n".join(
        (
            f"Mission {first['mission']} (deterministic actions, C5 safety layer on):",
            format_table(legs, _LEG_COLUMNS),
            f"Task set {first['task_set_name']} ({first['eval_tasks']} tasks; "
            f"{len(reports)} polic{'y' if len(reports) == 1 else 'ies'} and the baselines on the "
            f"same tasks), protocol {first['protocol']} ({PROTOCOLS[first['protocol']]}); "
            "mean per task, vs stay = reward per agent minus stay's on the same tasks:",
            format_table(task_sets, _TASK_SET_COLUMNS),
            f"Decision latency for one task alone: {latency}",
        )
    )


# ----------------------------------------------------------------------------- formations


@dataclass(frozen=True, kw_only=True)
class MissionFormation:
    """The formation one method flies on one leg of a mission (float64, CPU)."""

    method: str
    """``"LAA"``, ``"RAA"``, ``"stay"`` or the trained run's algorithm name."""
    leg: int
    """Mission leg, 1-based (leg k serves BS k)."""
    positions_m: Tensor
    """``[N, 3]`` hover positions [m]."""
    weights: Tensor
    """``[N]`` excitation current weights in [0, 1]."""
    bs_position_m: Tensor
    """``[3]`` the BS served on this leg [m]."""
    scenario: Scenario
    """The scenario the formation was flown in."""
    rate_bps: float
    """Rate of the leg as the environment computed it [bit/s]."""
    gain: float
    """Array gain of the leg as the environment computed it (linear)."""


@dataclass(frozen=True)
class MissionTrace:
    """Where the swarm was at each stage of a mission, and the per-leg report."""

    stages: tuple[str, ...]
    """``start``, then one stage per BS."""
    positions_m: Array
    """``[K + 1, N, 3]`` positions [m] at the start and after each leg (float64)."""
    weights: Array
    """``[K + 1, N]`` excitation weights (float64)."""
    legs: list[dict[str, float]]
    """:func:`mission_report` of the mission."""


def mission_trace(policy: DeterministicPolicy, mission: Mission = PAPER_MISSION) -> MissionTrace:
    """The mission flown by ``policy`` in one task of its own env (seeded by its evaluation
    seed), from the mission's start."""
    env = policy.make_env(1, seed=policy.config.eval_seed)
    start, weights = mission.start(env)
    infos = run_mission(env, policy, mission)
    positions = [start, *(info["position_m"][0] for info in infos)]
    excitations = [weights, *(info["weight"][0] for info in infos)]
    return MissionTrace(
        stages=("start", *(f"BS {leg + 1} formation" for leg in range(len(infos)))),
        positions_m=torch.stack(positions).double().cpu().numpy(),
        weights=torch.stack(excitations).double().cpu().numpy(),
        legs=mission_report(infos),
    )


def mission_policy(source: str | Path, scenario: Scenario | None = None) -> DeterministicPolicy:
    """The policy of ``source`` as the mission studies fly it: a geometric baseline in
    ``scenario`` (default the paper's) in float64, or a trained run as it was trained."""
    if Path(source).is_dir():
        return load_policy(source)
    return load_policy(source, scenario=scenario or Scenario(), dtype="float64")


def mission_formations(
    source: str | Path, mission: Mission = PAPER_MISSION, scenario: Scenario | None = None
) -> list[MissionFormation]:
    """The formations ``source`` flies on every leg of ``mission``.

    Args:
        source: ``"laa"``, ``"raa"`` or ``"stay"`` (a fixed baseline in ``scenario``, float64),
            or a run directory (its trained policy, deterministic actions, its own scenario).
        mission: the mission (default the paper's two-BS mission).
        scenario: the scenario of a geometric baseline (default the paper's); ignored for a run.

    Returns:
        One :class:`MissionFormation` per leg.

    Raises:
        ValueError: ``source`` is neither a formation name nor a run directory.
    """
    policy = mission_policy(source, scenario)
    trace = mission_trace(policy, mission)
    method = policy.algo if Path(source).is_dir() else label_of(policy.name)
    # in the policy's dtype first, as the env saw them
    bs_positions = torch.tensor(mission.bs_positions_m, dtype=policy.config.torch_dtype)
    return [
        MissionFormation(
            method=method,
            leg=leg + 1,
            positions_m=torch.from_numpy(trace.positions_m[leg + 1]),
            weights=torch.from_numpy(trace.weights[leg + 1]),
            bs_position_m=bs.to(_FORMATION_DTYPE),
            scenario=policy.config.scenario,
            rate_bps=report["rate_bps"],
            gain=report["gain"],
        )
        for leg, (report, bs) in enumerate(zip(trace.legs, bs_positions, strict=True))
    ]


@dataclass(frozen=True, kw_only=True)
class LinkGeometry:
    """The link of a formation to its BS, measured from the UVAA origin as the env does."""

    theta_rad: Tensor
    """Polar angle of the BS seen from the origin [rad] (> pi/2 for a ground BS)."""
    phi_rad: Tensor
    """Azimuth of the BS seen from the origin [rad]."""
    distance_m: Tensor
    """Origin-BS distance [m]."""
    elevation_deg: Tensor
    """Elevation angle of the link [deg] (paper Eq. 1)."""


def link_geometry(positions_m: Tensor, bs_position_m: Tensor) -> LinkGeometry:
    """Direction, distance and elevation of the BS seen from the centroid of ``positions_m``.

    Args:
        positions_m: ``[..., N, 3]`` UAV positions [m].
        bs_position_m: ``[..., 3]`` BS position [m].
    """
    origin = positions_m.mean(dim=-2)
    theta, phi, distance = direction_to(origin, bs_position_m)
    height = origin[..., 2] - bs_position_m[..., 2]
    horizontal = torch.linalg.vector_norm(bs_position_m[..., :2] - origin[..., :2], dim=-1)
    return LinkGeometry(
        theta_rad=theta,
        phi_rad=phi,
        distance_m=distance,
        elevation_deg=elevation_angle_deg(height, horizontal),
    )


# ----------------------------------------------------------------------------- explicit tasks
@dataclass(frozen=True)
class Deployment:
    """One deterministic slot of every task, flown in a policy's deployed env."""

    env: UVAAEnv
    """The env it was flown in (C5 safety layer on), one task per batch entry."""
    step: StepResult
    """Its step: per-agent reward ``[T, N]`` and the ``info`` metrics ``[T]``."""


def deploy(policy: DeterministicPolicy, tasks: Task) -> Deployment:
    """``policy``'s deterministic decisions on the T ``tasks``, flown through the C5 safety
    layer in its own env (observation, action mode, dtype; seeded by its ``eval_seed``)."""
    env = policy.make_env(tasks.start_positions.shape[0], seed=policy.config.eval_seed)
    return Deployment(env, env.step(policy(env.reset(task=tasks))))


@dataclass(frozen=True)
class MethodDecisions:
    """What one method decided on every task, and how long it took."""

    method: str
    """Label (``LAA``, a run's label, ``CMA-ES``, ...)."""
    kind: str
    """``start``, ``formation``, ``learned`` or ``optimiser``."""
    actions: Array
    """``[T, N, 4]`` actions in [0, 1] (float64), after the C5 safety layer."""
    latency_ms_per_task: float
    """Decision time per task [ms]: a policy's batched forward pass over the T tasks divided by
    T, an optimiser's wall time per task."""
    latency_ms_single_task: float = math.nan
    """A policy's forward pass for one task alone [ms]; NaN for the others."""
    decided: Array | None = None
    """``[T, N, 4]`` a policy's actions before the safety layer; ``None`` = ``actions`` (the
    optimisers' candidates are C5-feasible)."""


def policy_decisions(
    label: str, kind: str, policy: DeterministicPolicy, tasks: Task, repeats: int
) -> MethodDecisions:
    """Deterministic decisions of ``policy`` on ``tasks`` (absolute actions, the objective's
    decision variables) before and after the C5 safety layer, with their latency (mean of
    ``repeats`` forward passes)."""
    decided = policy.absolute_actions(tasks)
    safe = policy.deployed_actions(decided)
    env = policy.make_env(tasks.start_positions.shape[0], seed=policy.config.eval_seed)
    latency = decision_latency_ms(policy, env, repeats)
    return MethodDecisions(
        method=label,
        kind=kind,
        actions=safe.numpy(),
        decided=decided.numpy(),
        latency_ms_per_task=latency["latency_ms_per_task_batched"],
        latency_ms_single_task=latency["latency_ms_single_task"],
    )


def baseline_decisions(
    name: str, kind: str, scenario: Scenario, tasks: Task, repeats: int
) -> MethodDecisions:
    """A fixed baseline's decisions, in float64 as :func:`evaluate_formation` (stay then spends
    exactly zero energy)."""
    policy = load_policy(name, scenario=scenario, dtype="float64")
    return policy_decisions(label_of(name), kind, policy, tasks, repeats)


def run_decisions(
    label: str,
    run_dir: Path,
    scenario: Scenario,
    tasks: Task,
    repeats: int,
    *,
    energy_scale: float | None = None,
) -> MethodDecisions:
    """A trained run's decisions on ``tasks`` of ``scenario``; with ``energy_scale`` those at
    that energy preference (:func:`at_preference`: a preference-conditioned run is told it).

    Raises:
        InputError: the run was trained on another scenario (:func:`check_run_scenario`), or a
            bad ``energy_scale``.
    """
    policy = load_policy(run_dir)
    if energy_scale is not None:
        policy = at_preference(policy, energy_scale)
    check_run_scenario(label, run_dir, policy.config.scenario, scenario)
    return policy_decisions(label, "learned", policy, tasks, repeats)


DEPLOYMENT_FIELDS: tuple[str, ...] = ("position_error_std_m", "position_sync")
"""Scenario fields of deployment, not training (the hover error): a run may be scored under
another value of them."""


def check_run_scenario(
    label: str, run_dir: Path | str, trained: Scenario, wanted: Scenario
) -> None:
    """Refuse to score a run on a scenario it was not trained in (:data:`DEPLOYMENT_FIELDS`
    aside).

    Raises:
        InputError: one line naming every field that differs, the run's value and the study's.
    """
    differences = [
        f"{name}={getattr(trained, name)!r} (study: {getattr(wanted, name)!r})"
        for name in (item.name for item in dataclasses.fields(Scenario))
        if name not in DEPLOYMENT_FIELDS and getattr(trained, name) != getattr(wanted, name)
    ]
    if differences:
        raise InputError(
            f"run {label} ({run_dir}) was trained on another scenario than the study's: "
            f"{', '.join(differences)}; set the study's scenario.<field> to the run's"
        )
