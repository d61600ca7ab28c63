"""Deployed methods side by side: stay, fixed baselines and trained runs on two task sets, against
the robust global reference under hover error.

Every method (one policy per seed) is deployed, deterministic and through the C5 safety layer
(:func:`~uavcb.evaluate.deploy`), on two task sets:

* the runs' fixed evaluation set (:func:`~uavcb.experiments.tasks.run_task_set` of a reference
  run's config), against stay on the same tasks: reward per agent, its difference to stay's,
  the share of tasks on which it reaches at least stay's reward (``tie_tolerance`` counts as
  reaching it), violating pairs of the decision (before the safety layer) and of the flown
  formation (after), flight energy per task, the weighted reward terms' differences to stay's
  and the decision latency per task;
* the optimality-gap tasks (:func:`~uavcb.experiments.tasks.study_task_set`), where the
  expected reward under a per-axis Gaussian hover error (closed- or open-loop synchronisation,
  :mod:`uavcb.physics.position`) is compared with the *robust global reference*:
  :func:`~uavcb.optimise.global_search` maximising that expected reward, started also from every
  method's decision so that it is at least as good as each.

Intervals (:func:`~uavcb.experiments.stats.interval_estimate`) are over seeds and tasks together;
the share of tasks over seeds; fixed baselines have one "seed". A policy whose env is
conditioned on a preference (:class:`~uavcb.env.features.PreferenceConfig`) is told the
reference run's energy scale, and every other is scored with it
(:func:`~uavcb.evaluate.at_preference`), so that every method is scored with the same reward.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from numpy.typing import NDArray

from uavcb.env.core import Task
from uavcb.evaluate import at_preference, decision_latency_ms, deploy
from uavcb.experiments.grid import GridConfig
from uavcb.experiments.stats import interval_estimate
from uavcb.experiments.tasks import run_task_set, study_task_set
from uavcb.optimise import BatchObjective, GlobalSearchConfig, global_search
from uavcb.optimise.robust import ROBUST, decision_array
from uavcb.physics.position import SYNC_LOOPS
from uavcb.runs import DeterministicPolicy
from uavcb.runs.config import TrainConfig
from uavcb.scenario import Scenario
from uavcb.tables import Row
from uavcb.validation import check_choice, check_int, check_non_negative

__all__ = [
    "TERMS",
    "Comparison",
    "ComparisonConfig",
    "Deployed",
    "Methods",
    "compare_deployed",
    "deploy_seeds",
]

Array = NDArray[np.float64]

TERMS: tuple[str, ...] = ("transmission", "height", "energy", "to_bs", "cohesion")
"""The weighted reward terms whose differences to stay's the rows give (``vs_stay_<term>``)."""

Methods = Mapping[str, tuple[str, Sequence[DeterministicPolicy]]]
"""``label -> (kind, one policy per seed)``; stay first (every difference is to it)."""


@dataclass(frozen=True, kw_only=True)
class ComparisonConfig(GridConfig):
    """The task sets, the hover error and the robust reference of a comparison."""

    gap_tasks: int = 12
    """Tasks of the optimality-gap set (the optimality-gap study's first ``gap_tasks``)."""
    gap_task_seed: int = 31415
    """Seed of the optimality-gap tasks (the optimality-gap study's)."""
    position_error_std_m: float = 0.02
    """Per-axis hover error sigma [m] of the robust comparison: RTK-class GNSS hovering
    (~1-2 cm horizontally, 2-3 cm vertically; docs/assumptions.md)."""
    position_sync: str = "closed"
    """Synchronisation under position error: 'closed' (phases re-aligned on the BS, the
    realistic case) or 'open'."""
    robust_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(budget=8_000, restarts=2)
    )
    """The robust reference's search budget (per task)."""
    tie_tolerance: float = 1e-3
    """A reward within this of stay's counts as reaching it (reward per agent)."""
    latency_repeats: int = 20
    """Forward passes averaged per latency measurement."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "gap_tasks", "latency_repeats")
        check_int(self, "gap_task_seed", minimum=0)
        check_non_negative(self, "position_error_std_m", "tie_tolerance")
        check_choice(self, "position_sync", SYNC_LOOPS)


@dataclass(frozen=True)
class Deployed:
    """One method's deployed outcome on a task set, one row per seed: ``[S, K]`` arrays."""

    reward: Array
    """Reward per agent (mean over agents, d_min penalty included)."""
    violations_decided: Array
    """Violating pairs of the decisions (before the safety layer)."""
    violated_pairs: Array
    """Violating pairs of the flown formations (after it)."""
    energy_j: Array
    """Flight energy of the swarm [J]."""
    terms: Array
    """``[S, K, 5]`` the weighted reward terms (transmission, height, energy, U2B, U2U; mean
    over agents, paper Eq. 14)."""
    latency_us: float
    """Deterministic decision time per task in a batch [us] (mean over seeds)."""


def deploy_seeds(policies: Sequence[DeterministicPolicy], tasks: Task, repeats: int) -> Deployed:
    """Every policy (one per seed) on ``tasks``, deterministic and through the safety layer."""
    outcomes: list[dict[str, Array]] = []
    latencies = []
    for policy in policies:
        flown = deploy(policy, tasks)
        env, result = flown.env, flown.step
        weights = torch.tensor(policy.config.env.reward.weights, dtype=torch.float64)
        terms = torch.stack(
            [
                result.info[f"reward/{name}"].double().reshape(len(result.reward), -1).mean(-1)
                for name in TERMS
            ],
            dim=-1,
        )
        info = {
            "reward": result.reward.mean(dim=-1),
            "violations_decided": result.info["violated_pairs_decided"],
            "violated_pairs": result.info["violated_pairs"],
            "energy_j": result.info["total_energy_j"],
            "terms": terms * weights,
        }
        outcomes.append({key: value.double().cpu().numpy() for key, value in info.items()})
        latencies.append(decision_latency_ms(policy, env, repeats)["latency_ms_per_task_batched"])
    stacked = {key: np.stack([outcome[key] for outcome in outcomes]) for key in outcomes[0]}
    return Deployed(**stacked, latency_us=1e3 * float(np.mean(latencies)))


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare_deployed` measured."""

    rows: list[Row]
    """One row per method (reward, its difference to stay's, share of tasks, violations,
    energy, the reward terms over stay, the expected reward and its percentage of the robust
    reference, latency, and the caller's targets), the robust reference last."""
    tasks: list[Row]
    """Every seed of every method on every task of both sets."""
    robust_actions: Array
    """``[T, N, 4]`` the robust reference's formations (absolute actions)."""


def _interval(values: Array, name: str) -> Row:
    return interval_estimate(values).columns(name)


def _method_row(
    label: str,
    kind: str,
    deployed: Deployed,
    stay: Deployed,
    expected: Array,
    robust: Array,
    tolerance: float,
) -> Row:
    over_stay = deployed.reward - stay.reward[0]
    share = interval_estimate(100.0 * (over_stay >= -tolerance).mean(axis=1))
    return {
        "method": label,
        "kind": kind,
        "n_seeds": int(deployed.reward.shape[0]),
        **_interval(deployed.reward, "reward"),
        **_interval(over_stay, "reward_vs_stay"),
        **share.columns("at_least_stay_pct"),
        "violations_decided": float(deployed.violations_decided.mean()),
        "violated_pairs": float(deployed.violated_pairs.mean()),
        "energy_kj": float(deployed.energy_j.mean() / 1e3),
        **{
            f"vs_stay_{name}": float((deployed.terms[..., k] - stay.terms[0, :, k]).mean())
            for k, name in enumerate(TERMS)
        },
        **_interval(expected, "expected_reward"),
        **_interval(100.0 * expected / robust, "robust_pct"),
        "latency_us_per_task": deployed.latency_us,
    }


def _task_rows(label: str, task_set: str, values: Mapping[str, Array]) -> list[Row]:
    seeds, tasks = next(iter(values.values())).shape
    return [
        {
            "method": label,
            "task_set": task_set,
            "seed": seed,
            "task": task,
            **{name: float(array[seed, task]) for name, array in values.items()},
        }
        for seed in range(seeds)
        for task in range(tasks)
    ]


def compare_deployed(
    methods: Methods,
    reference: TrainConfig,
    config: ComparisonConfig,
    progress: bool,
    targets: Callable[[Row], Mapping[str, bool]] | None = None,
) -> Comparison:
    """Deploy every method on both task sets and compare it with stay and the robust reference
    (module docstring).

    Args:
        methods: stay first; every policy is scored with ``reference``'s reward (a conditioned
            one at its energy scale).
        reference: a run's config: its evaluation set, scenario and env (reward) score.
        config: the task sets, hover error and robust search.
        progress: show the robust search's progress.
        targets: ``row -> {name: met}`` added to each method's row as ``target_<name>``.
    """
    scenario = reference.scenario
    methods = {
        label: (kind, [at_preference(p, reference.env.reward.energy_scale) for p in policies])
        for label, (kind, policies) in methods.items()
    }
    eval_tasks = run_task_set(reference)
    gap_tasks = study_task_set(
        Scenario(num_uavs=scenario.num_uavs), config.gap_tasks, config.gap_task_seed
    )
    erring = scenario.with_(
        position_error_std_m=config.position_error_std_m, position_sync=config.position_sync
    )
    # the decisions are projected onto C5 already (deployed_actions): the objective flies them
    objective = BatchObjective(gap_tasks, erring, replace(reference.env, enforce_separation=False))

    deployed = {
        label: deploy_seeds(policies, eval_tasks, config.latency_repeats)
        for label, (_, policies) in methods.items()
    }
    decisions = {
        label: [
            policy.absolute_actions(gap_tasks, deployed=True).flatten(start_dim=-2).numpy()
            for policy in policies
        ]
        for label, (_, policies) in methods.items()
    }
    index = np.arange(config.gap_tasks)
    expected = {
        label: np.stack([objective(actions, index).reward for actions in per_seed])
        for label, per_seed in decisions.items()
    }
    initial = {
        f"{label} s{seed}": actions
        for label, per_seed in decisions.items()
        for seed, actions in enumerate(per_seed)
    }
    robust_results = global_search(objective, config.robust_search, progress, initial)
    robust_actions = decision_array(robust_results)
    robust = objective(robust_actions, index).reward[None, :]

    stay = deployed[next(iter(methods))]
    rows = []
    for label, (kind, _) in methods.items():
        row = _method_row(
            label, kind, deployed[label], stay, expected[label], robust, config.tie_tolerance
        )
        met = {} if targets is None else targets(row)
        rows.append({**row, **{f"target_{name}": value for name, value in met.items()}})
    deployed_only = {key: math.nan for key in rows[0] if key not in ("method", "kind")}
    rows.append(
        {
            **deployed_only,
            "method": ROBUST,
            "kind": "optimiser",
            "n_seeds": 1,
            **_interval(robust, "expected_reward"),
            **_interval(np.full_like(robust, 100.0), "robust_pct"),
        }
    )
    task_rows: list[Row] = []
    for label in methods:
        outcome = deployed[label]
        task_rows += _task_rows(
            label,
            "evaluation",
            {
                "reward": outcome.reward,
                "reward_vs_stay": outcome.reward - stay.reward[0],
                "violations_decided": outcome.violations_decided,
                "violated_pairs": outcome.violated_pairs,
                "energy_j": outcome.energy_j,
            },
        )
        task_rows += _task_rows(
            label,
            "optimality-gap",
            {
                "expected_reward": expected[label],
                "robust_reward": np.broadcast_to(robust, expected[label].shape),
            },
        )
    shape = (config.gap_tasks, scenario.num_uavs, 4)
    return Comparison(rows, task_rows, robust_actions.reshape(shape))
