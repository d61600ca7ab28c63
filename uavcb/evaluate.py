"""The evaluation protocol: the two-BS mission (paper Table III), the fixed task set, latency.

* Mission: from the mission's seeded start, the swarm serves BS 1, then flies from that
  formation to serve BS 2 (:mod:`uavcb.env.missions`); per leg the rate [bit/s], the total
  flight energy [J], the array gain, d_min violations and flight time.
* Task set: deterministic actions on the run's fixed seeded evaluation tasks (``eval/*``).
* Decision latency: wall time of one deterministic forward pass for one task and per task in a
  batch [ms].

Geometric baselines (LAA, RAA) fly to their formation, slots assigned by minimum energy, and
keep it for later legs (the paper's "/").
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from uavcb.algos.base import Learner
from uavcb.env.core import Observation, UVAAEnv
from uavcb.env.missions import MISSIONS, PAPER_MISSION, Mission, run_mission
from uavcb.registry import ALGORITHMS
from uavcb.scenario import Scenario
from uavcb.train import (
    TrainConfig,
    build_config,
    build_learner,
    evaluate_on_tasks,
    load_learner,
    make_env,
)

__all__ = [
    "mission_report",
    "baseline_config",
    "formation_policy",
    "evaluate_formation",
    "decision_latency_ms",
    "evaluate_learner",
    "evaluate_run",
]

Act = Callable[[Observation], Tensor]


def mission_report(infos: list[dict[str, Tensor]]) -> list[dict[str, float]]:
    """Per-leg physical outcome of a mission (task 0 of the env's batch)."""
    return [
        {
            "leg": leg + 1,
            "rate_bps": float(info["rate_bps"][0]),
            "energy_j": float(info["total_energy_j"][0]),
            "gain": float(info["gain"][0]),
            "violated_pairs": float(info["violated_pairs"][0]),
            "min_distance_m": float(info["min_distance_m"][0]),
            "flight_time_s": float(info["flight_time_s"][0].max()),
        }
        for leg, info in enumerate(infos)
    ]


def formation_policy(env: UVAAEnv, name: str) -> Act:
    """The fixed baseline ``name`` (``laa``, ``raa``) as a function of ``env``'s observations.

    ``env`` must use the ``ep`` or ``agent_specific`` global state (where positions are read).
    """
    config = replace(baseline_config(name, env.scenario), env=env.config)
    policy = build_learner(config, env)

    def act(observation: Observation) -> Tensor:
        return policy.act(observation.obs, observation.state, deterministic=True).actions

    return act


def evaluate_formation(
    name: str, scenario: Scenario | None = None, mission: Mission = PAPER_MISSION
) -> list[dict[str, float]]:
    """Mission report of a geometric baseline (``laa`` or ``raa``), in float64."""
    config = baseline_config(name, scenario)
    env = UVAAEnv(config.scenario, dtype=torch.float64, config=config.env)
    return mission_report(run_mission(env, formation_policy(env, name), mission))


def baseline_config(name: str, scenario: Scenario | None = None) -> TrainConfig:
    """The config of a fixed (non-trainable) registry entry, optionally on ``scenario``."""
    if name not in ALGORITHMS or ALGORITHMS[name].trainable:
        fixed = sorted(key for key, spec in ALGORITHMS.items() if not spec.trainable)
        raise ValueError(f"baseline must be one of {fixed}, got {name!r}")
    config = build_config(name, for_training=False)
    return config if scenario is None else replace(config, scenario=scenario)


def decision_latency_ms(learner: Learner, env: UVAAEnv, repeats: int = 50) -> dict[str, float]:
    """Deterministic decision time: one task alone, and per task within ``env``'s batch [ms]."""
    observation = env.reset()
    single = Observation(observation.obs[:1], observation.state[:1])

    def timed(obs: Observation) -> float:
        with torch.no_grad():
            learner.act(obs.obs, obs.state, deterministic=True)
            start = time.perf_counter()
            for _ in range(repeats):
                learner.act(obs.obs, obs.state, deterministic=True)
        return (time.perf_counter() - start) / repeats * 1e3

    return {
        "latency_ms_single_task": timed(single),
        "latency_ms_per_task_batched": timed(observation) / env.num_envs,
    }


def evaluate_learner(
    config: TrainConfig, learner: Learner, mission: Mission = PAPER_MISSION
) -> dict[str, Any]:
    """The whole protocol for a trained learner."""
    mission_env = make_env(config, 1, seed=config.eval_seed)

    def act(observation: Observation) -> Tensor:
        return learner.act(observation.obs, observation.state, deterministic=True).actions

    with torch.no_grad():
        legs = mission_report(run_mission(mission_env, act, mission))
    task_env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    task_set = evaluate_on_tasks(learner, task_env, task_env.sample_tasks())
    return {
        "algo": config.algo,
        "mission": mission.name,
        "legs": legs,
        "task_set": task_set,
        **decision_latency_ms(learner, task_env),
    }


def evaluate_run(
    run_dir: Path | str, mission_name: str = PAPER_MISSION.name, write: bool = True
) -> dict[str, Any]:
    """Evaluate a run directory, or a fixed baseline by name (``laa``, ``raa``).

    A run directory gets ``evaluation.json`` unless ``write`` is False.
    """
    if mission_name not in MISSIONS:
        raise ValueError(f"mission must be one of {sorted(MISSIONS)}, got {mission_name!r}")
    mission = MISSIONS[mission_name]
    name = str(run_dir)
    if name in ALGORITHMS and not ALGORITHMS[name].trainable:
        config = baseline_config(name)
        learner = build_learner(config, make_env(config, 1, seed=0))
        report = evaluate_learner(config, learner, mission)
        report["reference_laa"] = evaluate_formation("laa", config.scenario, mission)
        return report
    config, learner = load_learner(Path(run_dir))
    report = evaluate_learner(config, learner, mission)
    report["reference_laa"] = evaluate_formation("laa", config.scenario, mission)
    if write:
        (Path(run_dir) / "evaluation.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
