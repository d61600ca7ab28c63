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

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uavcb.experiments.comparison import ComparisonConfig, compare_deployed
from uavcb.experiments.grid import Grid, Variant
from uavcb.experiments.learning import CurveFigure, LearningResult, learning_result, write_curves
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.optimise import TINY_GLOBAL_SEARCH, GlobalSearchConfig
from uavcb.optimise.robust import ROBUST
from uavcb.plotting import FORMATION_GREYS, palette_for, plot_interval_estimates, save_table_csv
from uavcb.registry import label_of
from uavcb.runs import DeterministicPolicy, baseline_like, load_policy
from uavcb.tables import Column, Row, format_table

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

OURS = "ours"
"""The key of the method of our own."""

BASELINES: tuple[str, ...] = ("stay", "laa", "raa")
"""Fixed references deployed on the same tasks (stay first: every difference is to it)."""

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
class VersusStayConfig(ComparisonConfig):
    """Grid (budget, seeds, variants), task sets and the position error of the comparison."""

    variants: tuple[str, ...] = tuple(variant.key for variant in VARIANTS)
    """Keys of :data:`VARIANTS` to train and compare."""
    run_overrides: tuple[str, ...] = ()
    """``key=value`` run-config overrides of every variant, e.g.
    ``[env.reward.energy_scale=4.0]`` (a reward where moving pays); the baselines are scored
    with the runs' reward."""

    def __post_init__(self) -> None:
        super().__post_init__()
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


def _targets(row: Row) -> dict[str, bool]:
    """Which of :data:`TARGETS` a method's row meets."""
    return {
        "reward_vs_stay": float(row["reward_vs_stay"]) >= 0.0,
        "at_least_stay_pct": float(row["at_least_stay_pct"]) >= 50.0,
        "violated_pairs": float(row["violated_pairs"]) == 0.0,
        "robust_pct": float(row["robust_pct"]) >= 99.0,
    }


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
    methods: dict[str, tuple[str, list[DeterministicPolicy]]] = {
        label_of(name): ("baseline", [baseline_like(name, first)]) for name in BASELINES
    }
    labels = runs.grid.labels
    for key, run_dirs in finished.items():
        if run_dirs:
            methods[labels[key]] = ("learned", [load_policy(run_dir) for run_dir in run_dirs])
    comparison = compare_deployed(methods, first, config, context.progress, _targets)
    return VersusStayResult(config, comparison.rows, comparison.tasks, learning)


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
