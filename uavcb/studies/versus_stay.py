"""Learners against doing nothing (beyond the paper): action modes, observation frames and the
method of our own, next to stay and the robust global reference.

With the paper's reward every learner trained with the paper's absolute-target action (Eq. 11)
ends below "stay" (every UAV keeps its start, I = 1), which spends no energy. This study trains
a grid of variants over seeds and deploys each run (deterministic actions, the C5 safety layer
on, :meth:`~uavcb.runs.DeterministicPolicy.make_env`) on two task sets:

* the runs' fixed evaluation set (``eval_tasks`` from ``eval_seed``, the tasks of ``eval/*``),
  against stay on the same tasks: reward per agent, its difference to stay's, the share of
  tasks on which it reaches at least stay's reward (``tie_tolerance`` counts as reaching it),
  violating pairs of the decision (before the safety layer) and of the flown formation (after),
  flight energy per task and the decision latency per task;
* the optimality-gap study's tasks (:func:`uavcb.experiments.tasks.study_task_set`),
  where the expected reward under a per-axis Gaussian hover error ``position_error_std_m``
  (closed- or open-loop synchronisation, :mod:`uavcb.physics.position`) is compared with the
  *robust global reference*: :func:`~uavcb.optimise.global_search` maximising that
  expected reward, started also from every method's decision so that it is at least as good as
  each.

Intervals (:func:`~uavcb.experiments.stats.interval_estimate`): over seeds and tasks
together (the crossed two-way bootstrap of ``[seeds, tasks]`` scores); the share of tasks
over seeds. Fixed baselines have one "seed". The method's
targets (:data:`TARGETS`) are checked per method and reported.

Outputs (``OUT/``): ``versus_stay.csv`` (one row per method), ``versus_stay_tasks.csv`` (every
run on every task of both sets), ``versus_stay_intervals.png/.csv`` (intervals of the reward
over stay and of the percentage of the robust reference), the learning curves with stay's
level (``versus_stay_reward.png/.csv``, as the learning studies); the runner adds
``sources.csv`` and the config.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from uavcb.env.core import Task
from uavcb.evaluate import decision_latency_ms, deploy
from uavcb.experiments.grid import Grid, GridConfig, Variant
from uavcb.experiments.learning import CurveFigure, LearningResult, learning_result, write_curves
from uavcb.experiments.stats import interval_estimate
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import run_task_set, study_task_set
from uavcb.optimise import TINY_GLOBAL_SEARCH, BatchObjective, GlobalSearchConfig, global_search
from uavcb.physics.position import SYNC_LOOPS
from uavcb.plotting import FORMATION_GREYS, palette_for, plot_interval_estimates, save_table_csv
from uavcb.registry import label_of
from uavcb.runs import DeterministicPolicy, baseline_like, load_policy
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_choice, check_int, check_non_negative

__all__ = [
    "BASELINES",
    "TARGETS",
    "VARIANTS",
    "VERSUS_STAY",
    "VersusStay",
    "VersusStayConfig",
    "VersusStayResult",
]

Array = NDArray[np.float64]

DISPLACEMENT = "env.action_mode=displacement"

VARIANTS: tuple[Variant, ...] = (
    Variant(key="absolute", label="HATRPO-UCB (paper: absolute)", algo="hatrpo-ucb"),
    Variant(
        key="absolute-reference",
        label="HATRPO-UCB absolute, reference frame",
        algo="hatrpo-ucb",
        overrides=("env.observation_frame=reference",),
    ),
    Variant(
        key="absolute-plain",
        label="HATRPO-UCB absolute, plain observation",
        algo="hatrpo-ucb",
        overrides=("env.observation=plain",),
    ),
    Variant(
        key="displacement-half-box",
        label="HATRPO-UCB displacement +-L/2",
        algo="hatrpo-ucb",
        overrides=(DISPLACEMENT, "env.displacement_range_m=50.0"),
    ),
    Variant(
        key="displacement",
        label="HATRPO-UCB displacement +-5 m",
        algo="hatrpo-ucb",
        overrides=(DISPLACEMENT,),
    ),
    Variant(
        key="ours-linear",
        label="HATRPO-UCB-D w/o cubic map (linear +-L/2)",
        algo="hatrpo-ucb-d",
        overrides=("env.displacement_exponent=1.0",),
    ),
    Variant(
        key="ours-paper-weights",
        label="HATRPO-UCB-D w/o weight map (I = w)",
        algo="hatrpo-ucb-d",
        overrides=("env.weight_exponent=1.0",),
    ),
    Variant(
        key="ours-no-safety",
        label="HATRPO-UCB-D w/o safety layer in training",
        algo="hatrpo-ucb-d",
        overrides=("env.enforce_separation=false",),
    ),
    Variant(key="ours", label="HATRPO-UCB-D (ours)", algo="hatrpo-ucb-d"),
)
"""The paper's method as published, the action mode and observation readings one at a time,
and the method of our own with each of its parts removed (last: the full method)."""

TERMS: tuple[str, ...] = ("transmission", "height", "energy", "to_bs", "cohesion")
"""The weighted reward terms whose differences to stay's the rows give (``vs_stay_<term>``)."""

OURS = "ours"
"""The key of the method of our own."""

BASELINES: tuple[str, ...] = ("stay", "laa", "raa")
"""Fixed references deployed on the same tasks (stay first: every difference is to it)."""

ROBUST = "global (robust)"
"""The robust global reference's label."""

TARGETS: dict[str, str] = {
    "reward_vs_stay": "mean reward over stay >= 0",
    "at_least_stay_pct": ">= 50 % of tasks at least stay's reward",
    "violated_pairs": "zero violating pairs after the safety layer",
    "robust_pct": ">= 99 % of the robust global reference under position error",
}
"""The method's targets (issue: learners that beat doing nothing)."""

CURVES = CurveFigure(
    stem="versus_stay_reward",
    metric="eval/reward",
    ylabel="Reward per agent (evaluation tasks)",
    title="Action modes, observation frames and HATRPO-UCB-D against stay",
    baselines=("stay",),
)
"""Learning curves of every variant with stay's level on the same tasks."""


@dataclass(frozen=True, kw_only=True)
class VersusStayConfig(GridConfig):
    """Grid (budget, seeds, variants), task sets and the position error of the comparison."""

    variants: tuple[str, ...] = tuple(variant.key for variant in VARIANTS)
    """Keys of :data:`VARIANTS` to train and compare."""
    run_overrides: tuple[str, ...] = ()
    """``key=value`` run-config overrides of every variant, e.g.
    ``[env.reward.energy_scale=4.0]`` (a reward where moving pays); the baselines are scored
    with the runs' reward."""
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
        for item in self.run_overrides:
            if "=" not in item:
                raise ValueError(f"run_overrides must look like key=value, got {item!r}")
        known = {variant.key for variant in VARIANTS}
        unknown = [key for key in self.variants if key not in known]
        if unknown or not self.variants:
            raise ValueError(f"variants must be keys of {sorted(known)}, got {self.variants}")

    @property
    def chosen_variants(self) -> tuple[Variant, ...]:
        """The chosen variants, in :data:`VARIANTS` order, with :attr:`run_overrides`."""
        return tuple(
            replace(variant, overrides=(*variant.overrides, *self.run_overrides))
            for variant in VARIANTS
            if variant.key in self.variants
        )


VERSUS_STAY_PRESETS: dict[str, VersusStayConfig] = {
    "tiny": VersusStayConfig(
        budget="tiny",
        seeds=2,
        variants=("absolute", "displacement", "ours"),
        gap_tasks=3,
        robust_search=TINY_GLOBAL_SEARCH,
        latency_repeats=2,
    ),
    "quick": VersusStayConfig(),
    "paper": VersusStayConfig(
        budget="paper", gap_tasks=32, robust_search=GlobalSearchConfig(budget=30_000)
    ),
}
"""Presets: ``tiny`` (tests: N = 3, three variants), ``quick`` (N = 16, 200 epochs, 3 seeds, 12
optimality-gap tasks) and ``paper`` (2000 epochs, 3 seeds, 32 tasks)."""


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
class VersusStayResult:
    """What the study measured."""

    config: VersusStayConfig
    """The study's config."""
    rows: list[Row]
    """One row per method (reward, its difference to stay's, share of tasks, violations,
    energy, the percentage of the robust reference, latency, targets met)."""
    tasks: list[Row]
    """Every seed of every method on every task of both sets."""
    learning: LearningResult
    """The grid's runs and learning curves."""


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
    robust_pct = _interval(100.0 * expected / robust, "robust_pct")
    met = {
        "reward_vs_stay": float(over_stay.mean()) >= 0.0,
        "at_least_stay_pct": share.estimate >= 50.0,
        "violated_pairs": float(deployed.violated_pairs.max()) == 0.0,
        "robust_pct": float(robust_pct["robust_pct"]) >= 99.0,
    }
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
        **robust_pct,
        "latency_us_per_task": deployed.latency_us,
        **{f"target_{name}": value for name, value in met.items()},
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


def versus_stay_result(
    config: VersusStayConfig, runs: TrainedRuns, context: StudyContext
) -> VersusStayResult:
    """Deploy every finished run and the fixed baselines on the evaluation set and the
    optimality-gap tasks (module docstring)."""
    learning = learning_result((CURVES,), runs)
    finished = learning.runs
    first = runs.first_config()
    if first is None:
        return VersusStayResult(config, [], [], learning)
    scenario = first.scenario
    eval_tasks = run_task_set(first)
    gap_tasks = study_task_set(
        Scenario(num_uavs=scenario.num_uavs), config.gap_tasks, config.gap_task_seed
    )
    erring = scenario.with_(
        position_error_std_m=config.position_error_std_m, position_sync=config.position_sync
    )
    # the decisions are projected onto C5 already (deployed_actions): the objective flies them
    objective = BatchObjective(gap_tasks, erring, replace(first.env, enforce_separation=False))

    methods: dict[str, tuple[str, list[DeterministicPolicy]]] = {
        label_of(name): ("baseline", [baseline_like(name, first)]) for name in BASELINES
    }
    labels = runs.grid.labels
    for key, run_dirs in finished.items():
        if run_dirs:
            methods[labels[key]] = ("learned", [load_policy(run_dir) for run_dir in run_dirs])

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
    robust_results = global_search(objective, config.robust_search, context.progress, initial)
    robust_actions = np.stack([result.actions.reshape(-1) for result in robust_results])
    robust = objective(robust_actions, index).reward[None, :]

    stay = deployed[label_of("stay")]
    rows = [
        _method_row(
            label, kind, deployed[label], stay, expected[label], robust, config.tie_tolerance
        )
        for label, (kind, _) in methods.items()
    ]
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
    return VersusStayResult(config, rows, task_rows, learning)


# ----------------------------------------------------------------------------- outputs
def _interval_rows(rows: Sequence[Row], config: VersusStayConfig) -> list[Row]:
    sigma = f"{config.position_error_std_m * 100:g} cm"
    panels = (
        ("reward_vs_stay", "Reward per agent over stay\n(evaluation tasks)"),
        (
            "robust_pct",
            f"% of the robust global reference\n(sigma {sigma}, {config.position_sync} loop)",
        ),
    )
    return [
        {
            "panel": title,
            "method": row["method"],
            "estimate": row[name],
            "ci_low": row[f"{name}_ci_low"],
            "ci_high": row[f"{name}_ci_high"],
        }
        for name, title in panels
        for row in rows
        if name in row and row["method"] != ROBUST
    ]


_COLUMNS = (
    Column("method", "method"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("vs stay", "reward_vs_stay", 1.0, "+.3f"),
    Column("95 % CI", "reward_vs_stay_ci_low", 1.0, "+.3f"),
    Column("", "reward_vs_stay_ci_high", 1.0, "+.3f"),
    Column(">= stay (%)", "at_least_stay_pct", 1.0, ".0f"),
    Column("viol. decided", "violations_decided", 1.0, ".2f"),
    Column("flown", "violated_pairs", 1.0, ".2f"),
    Column("energy (kJ)", "energy_kj", 1.0, ".2f"),
    Column("% robust", "robust_pct", 1.0, ".2f"),
    Column("95 % CI", "robust_pct_ci_low", 1.0, ".2f"),
    Column("", "robust_pct_ci_high", 1.0, ".2f"),
    Column("us/task", "latency_us_per_task", 1.0, ".2f"),
)


def label_of_variant(key: str) -> str:
    """The legend label of the variant ``key``."""
    return next(variant.label for variant in VARIANTS if variant.key == key)


class VersusStay(Study[VersusStayConfig, VersusStayResult]):
    """Learners against doing nothing (module docstring)."""

    def grid(self, config: VersusStayConfig) -> Grid:
        return Grid.of(config.chosen_variants, config)

    def compute(
        self, config: VersusStayConfig, runs: TrainedRuns, context: StudyContext
    ) -> VersusStayResult:
        return versus_stay_result(config, runs, context)

    def write(self, result: VersusStayResult, out_dir: Path) -> list[Path]:
        written = write_curves((CURVES,), result.learning, out_dir)
        if not result.rows:
            return written
        written.append(save_table_csv(result.rows, out_dir / "versus_stay.csv"))
        written.append(save_table_csv(result.tasks, out_dir / "versus_stay_tasks.csv"))
        learned = [str(row["method"]) for row in result.rows if row["kind"] == "learned"]
        written.extend(
            plot_interval_estimates(
                _interval_rows(result.rows, result.config),
                out_dir / "versus_stay_intervals.png",
                title="Deployed decisions (C5 safety layer on)\nmean over seeds and tasks, 95 % CI",
                colors={**palette_for(learned), **FORMATION_GREYS},
            )
        )
        return written

    def table(self, result: VersusStayResult) -> str:
        if not result.rows:
            return "no finished run"
        config = result.config
        lines = [
            f"Deployed on the evaluation set (reward, vs stay, share of tasks, violations, energy) "
            f"and on {config.gap_tasks} optimality-gap tasks under a "
            f"{config.position_error_std_m:g} m "
            f"hover error ({config.position_sync} loop: % of the robust global reference); mean "
            "over seeds and tasks [95 % CI]:",
            format_table(result.rows, _COLUMNS),
        ]
        ours = next((row for row in result.rows if row["method"] == label_of_variant(OURS)), None)
        if ours is not None:
            lines.append(
                "HATRPO-UCB-D targets: "
                + "; ".join(
                    f"{text}: {'met' if ours[f'target_{name}'] else 'not met'}"
                    for name, text in TARGETS.items()
                )
            )
        return "\n".join(lines)


VERSUS_STAY = VersusStay(
    name="versus-stay",
    description="learners against doing nothing: absolute vs displacement actions, the two "
    "observation frames and HATRPO-UCB-D, deployed beside stay, LAA, RAA and the robust "
    "global reference under RTK-class position error",
    presets=VERSUS_STAY_PRESETS,
)
"""The comparison with stay and the robust reference (the issue's table)."""
