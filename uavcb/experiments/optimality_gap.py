"""Optimality gap (beyond the paper): learned policies against per-task optimisation.

The paper argues that solving each task's optimisation problem (UCBMOP, paper Eq.
optimization_problem_1..6) is too slow and that MADRL learns a good trade-off instead; it never
measures how far the learned policies are from what per-task optimisation reaches. Here, on a
fixed seeded set of evaluation tasks of the paper scenario (random starts, BS 1-10 km away), every
method decides once per task:

* the geometric baselines LAA and RAA, and every given trained run (deterministic actions);
* the start formation ("stay": nobody flies, I = 1);
* the per-task optimisers of :mod:`uavcb.baselines.search`, CMA-ES and differential evolution,
  maximising the same scalarised reward the learners see (mean over agents of the env's reward).

All decisions are scored in one float64 environment. The reference of a task is the better of
CMA-ES and DE on it (feasible first, then reward). Per method and task the reward and the rate
as a percentage of the reference's, the energy [J], its percentage of the reference's energy
(undefined, and left out, for tasks where the reference spends less than ``energy_floor_j``), the
reward gap and the excess energy; over tasks the mean with a 95 % percentile-bootstrap interval
(:func:`uavcb.experiments.aggregate.interval_row`, tasks resampled). Decision latency per task:
a policy's deterministic forward pass (:func:`uavcb.evaluate.decision_latency_ms`, one task
alone and per task in a batch of all tasks), an optimiser's wall time per task (CMA-ES runs all
tasks in one batch, so its time is shared; DE runs them one by one).

For the first few tasks NSGA-II (:func:`uavcb.baselines.search.nsga2_front`) gives the Pareto
front of rate against flight energy, with every method's (energy, rate) point beside it and the
best rate the front reaches without spending more energy than the method (and the least energy
it needs for the method's rate). Every method's decision is in NSGA-II's initial population, so
the front is the best known one: a feasible decision lies on it or is dominated by it.

Outputs (``OUT/``): ``optimality_gap.png/.csv`` (bars with intervals, tidy rows),
``optimality_gap_table.csv`` (one row per method), ``optimality_gap_tasks.csv`` (every method
on every task), ``optimality_gap_pareto.png/.csv`` and ``optimality_gap_config.json``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from uavcb.algos.base import Learner
from uavcb.baselines.search import (
    BatchObjective,
    CMAESConfig,
    DEConfig,
    Evaluation,
    NSGA2Config,
    ParetoFront,
    SearchResult,
    check_formations,
    cmaes_search,
    de_search,
    nsga2_front,
    start_actions,
)
from uavcb.env.core import Task, UVAAEnv
from uavcb.evaluate import baseline_config, decision_latency_ms
from uavcb.experiments.aggregate import Row, interval_row
from uavcb.plots import palette_for, plot_bar_intervals, plot_pareto_fronts, save_table_csv
from uavcb.scenario import Scenario
from uavcb.train import TrainConfig, build_learner, load_learner, make_env
from uavcb.validation import check_int, check_positive

__all__ = [
    "OptimalityGapConfig",
    "OPTIMALITY_GAP_PRESETS",
    "MethodDecisions",
    "OptimalityGapStudy",
    "evaluation_tasks",
    "optimality_gap_study",
    "write_outputs",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

START = "stay"
"""Label of the start formation (nobody flies, uniform excitation)."""
REFERENCE = "optimiser"
"""What the percentages are relative to: per task the better of CMA-ES and DE."""
_OPTIMISERS = ("CMA-ES", "DE")
_QUANTITIES = (
    "reward_pct",
    "rate_pct",
    "energy_pct",
    "reward",
    "rate_bps",
    "total_energy_j",
    "reward_gap",
    "energy_excess_j",
    "violated_pairs",
)
_PANELS = (
    ("reward_pct", "reward (% of optimiser)"),
    ("rate_pct", "rate (% of optimiser)"),
    ("total_energy_j", "flight energy (J)"),
    ("latency_ms_per_task", "decision latency (ms per task, log)"),
)


@dataclass(frozen=True, kw_only=True)
class OptimalityGapConfig:
    """Tasks, methods and optimiser budgets of the optimality-gap study."""

    num_uavs: int = 16
    """Swarm size N of the paper scenario; trained runs must share the study's scenario."""
    tasks: int = 12
    """Evaluation tasks T (seeded starts and BSs of the training distribution)."""
    task_seed: int = 31415
    """Seed of the evaluation tasks (not the training runs' evaluation seed)."""
    baselines: tuple[str, ...] = ("laa", "raa")
    """Geometric baselines evaluated beside the runs."""
    cmaes: CMAESConfig = field(default_factory=lambda: CMAESConfig(budget=100_000, population=32))
    """CMA-ES budget and settings (per task)."""
    de: DEConfig = field(default_factory=lambda: DEConfig(budget=100_000))
    """Differential-evolution budget and settings (per task)."""
    nsga2: NSGA2Config = field(default_factory=lambda: NSGA2Config(budget=30_000))
    """NSGA-II budget and settings of the Pareto fronts (per task)."""
    pareto_tasks: int = 3
    """The first this many tasks get a Pareto front (0 = none)."""
    latency_repeats: int = 20
    """Forward passes averaged per policy latency measurement."""
    energy_floor_j: float = 1.0
    """A reference spending less than this [J] counts as spending nothing: a method's energy is
    then no percentage of it (``energy_pct`` NaN, the task left out of that mean)."""

    def __post_init__(self) -> None:
        check_int(self, "num_uavs", minimum=2)
        check_int(self, "tasks", "latency_repeats")
        check_int(self, "task_seed", "pareto_tasks", minimum=0)
        check_positive(self, "energy_floor_j")
        if self.pareto_tasks > self.tasks:
            raise ValueError(
                f"pareto_tasks must be <= tasks ({self.tasks}), got {self.pareto_tasks}"
            )
        check_formations(self, "baselines")

    @property
    def scenario(self) -> Scenario:
        """The paper scenario with ``num_uavs`` UAVs."""
        return Scenario(num_uavs=self.num_uavs)


OPTIMALITY_GAP_PRESETS: dict[str, OptimalityGapConfig] = {
    "tiny": OptimalityGapConfig(
        num_uavs=3,
        tasks=4,
        cmaes=CMAESConfig(budget=400, population=12),
        de=DEConfig(budget=400, population=20),
        nsga2=NSGA2Config(budget=400, population=20),
        pareto_tasks=2,
        latency_repeats=3,
    ),
    "quick": OptimalityGapConfig(),
    "paper": OptimalityGapConfig(
        tasks=32,
        cmaes=CMAESConfig(budget=400_000, population=32),
        de=DEConfig(budget=400_000),
        nsga2=NSGA2Config(budget=100_000, population=200),
        pareto_tasks=4,
        latency_repeats=50,
    ),
}
"""Presets: ``tiny`` (tests, N = 3, seconds), ``quick`` (N = 16, 12 tasks, 1e5 evaluations per
task and optimiser, minutes on one core) and ``paper`` (32 tasks, 4e5 evaluations)."""


# ----------------------------------------------------------------------------- decisions
@dataclass(frozen=True)
class MethodDecisions:
    """What one method decided on every task, and how long it took."""

    method: str
    """Label (``LAA``, a run's label, ``CMA-ES``, ...)."""
    kind: str
    """``start``, ``formation``, ``learned`` or ``optimiser``."""
    actions: Array
    """``[T, N, 4]`` actions in [0, 1] (float64)."""
    latency_ms_per_task: float
    """Decision time per task [ms]: a policy's batched forward pass over the T tasks divided by
    T, an optimiser's wall time per task; NaN for the start formation."""
    latency_ms_single_task: float = math.nan
    """A policy's forward pass for one task alone [ms]; NaN for the others."""


def evaluation_tasks(config: OptimalityGapConfig) -> Task:
    """The study's T tasks of the paper scenario, float64, from ``task_seed``."""
    env = UVAAEnv(
        config.scenario, num_envs=config.tasks, seed=config.task_seed, dtype=torch.float64
    )
    return env.sample_tasks()


def _policy_decisions(
    label: str, kind: str, config: TrainConfig, learner: Learner, tasks: Task, repeats: int
) -> MethodDecisions:
    """Deterministic actions of ``learner`` on ``tasks`` in its own env (observations, dtype)."""
    env = make_env(config, tasks.start_positions.shape[0], seed=config.eval_seed)
    with torch.no_grad():
        observation = env.reset(task=tasks)
        actions = learner.act(observation.obs, observation.state, deterministic=True).actions
    latency = decision_latency_ms(learner, env, repeats)
    return MethodDecisions(
        method=label,
        kind=kind,
        actions=actions.clamp(0.0, 1.0).double().cpu().numpy(),
        latency_ms_per_task=latency["latency_ms_per_task_batched"],
        latency_ms_single_task=latency["latency_ms_single_task"],
    )


def _baseline_decisions(
    name: str, scenario: Scenario, tasks: Task, repeats: int
) -> MethodDecisions:
    config = baseline_config(name, scenario)
    learner = build_learner(config, make_env(config, 1, seed=0))
    return _policy_decisions(name.upper(), "formation", config, learner, tasks, repeats)


def _run_decisions(
    label: str, run_dir: Path, scenario: Scenario, tasks: Task, repeats: int
) -> MethodDecisions:
    config, learner = load_learner(Path(run_dir))
    differences = [
        f"{name}={getattr(config.scenario, name)!r} (study: {getattr(scenario, name)!r})"
        for name in (f.name for f in dataclasses.fields(Scenario))
        if getattr(config.scenario, name) != getattr(scenario, name)
    ]
    if differences:
        raise ValueError(
            f"run {label} ({run_dir}) was trained on another scenario than the study's: "
            f"{', '.join(differences)}; choose the matching --preset"
        )
    return _policy_decisions(label, "learned", config, learner, tasks, repeats)


def _optimiser_decisions(results: list[SearchResult]) -> MethodDecisions:
    return MethodDecisions(
        method=results[0].method,
        kind="optimiser",
        actions=np.stack([result.actions for result in results]),
        latency_ms_per_task=float(np.mean([result.wall_time_s for result in results])) * 1e3,
    )


# ----------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class OptimalityGapStudy:
    """Every method on every task, the statistics over tasks and the Pareto fronts."""

    tasks: list[Row]
    """Per task and method: reward, rate_bps, total_energy_j, gain, violated_pairs and, against
    the task's reference, reward_pct, rate_pct, energy_pct (NaN where the reference spends less
    than ``energy_floor_j``), reward_gap (reference - method) and energy_excess_j (method -
    reference)."""
    summary: list[Row]
    """Per method: ``<quantity>_mean``, ``_ci_low``, ``_ci_high`` (95 % bootstrap over tasks)
    and ``_n`` (tasks with a finite value) for every quantity of ``tasks``, plus the latencies."""
    figure: list[Row]
    """Tidy rows of the bar figure: panel, method, estimate, ci_low, ci_high."""
    pareto: list[Row]
    """Pareto fronts (kind ``front``) and method points (kind ``method``): task, method,
    total_energy_j, rate_bps, reward, gain; method points also carry violated_pairs,
    ``front_rate_bps`` (the best rate on the front at no more energy), ``front_energy_j`` (the
    least energy on the front for at least the same rate) and ``dominated`` (1 if a front point
    is at least as good in both objectives and better in one)."""
    config: OptimalityGapConfig
    """The study's configuration."""


def _task_rows(
    decisions: list[MethodDecisions],
    evaluations: list[Evaluation],
    reference: Evaluation,
    energy_floor_j: float,
) -> list[Row]:
    rows: list[Row] = []
    for decision, evaluation in zip(decisions, evaluations, strict=True):
        for task in range(evaluation.reward.size):
            energy, ref_energy = evaluation.total_energy_j[task], reference.total_energy_j[task]
            rows.append(
                {
                    "task": task,
                    "method": decision.method,
                    "kind": decision.kind,
                    "reward": float(evaluation.reward[task]),
                    "rate_bps": float(evaluation.rate_bps[task]),
                    "total_energy_j": float(energy),
                    "gain": float(evaluation.gain[task]),
                    "violated_pairs": float(evaluation.violated_pairs[task]),
                    "reward_pct": float(100.0 * evaluation.reward[task] / reference.reward[task]),
                    "rate_pct": float(100.0 * evaluation.rate_bps[task] / reference.rate_bps[task]),
                    "energy_pct": float(100.0 * energy / ref_energy)
                    if ref_energy >= energy_floor_j
                    else math.nan,
                    "reward_gap": float(reference.reward[task] - evaluation.reward[task]),
                    "energy_excess_j": float(energy - ref_energy),
                }
            )
    return rows


def _summary_rows(decisions: list[MethodDecisions], task_rows: list[Row]) -> list[Row]:
    summary: list[Row] = []
    for decision in decisions:
        mine = [row for row in task_rows if row["method"] == decision.method]
        row: Row = {"method": decision.method, "kind": decision.kind, "n_tasks": len(mine)}
        for quantity in _QUANTITIES:
            values = np.array([float(r[quantity]) for r in mine])
            values = values[np.isfinite(values)]
            stats = interval_row(values) if values.size else {}
            for statistic in ("mean", "ci_low", "ci_high"):
                row[f"{quantity}_{statistic}"] = float(stats.get(statistic, math.nan))
            row[f"{quantity}_n"] = int(values.size)
        row["latency_ms_per_task"] = decision.latency_ms_per_task
        row["latency_ms_single_task"] = decision.latency_ms_single_task
        summary.append(row)
    return summary


def _figure_rows(summary: list[Row]) -> list[Row]:
    rows: list[Row] = []
    for quantity, panel in _PANELS:
        for entry in summary:
            if quantity.startswith("latency"):
                value = float(entry[quantity])
                if not math.isfinite(value):
                    continue
                estimate = low = high = value
            else:
                estimate, low, high = (
                    float(entry[f"{quantity}_{s}"]) for s in ("mean", "ci_low", "ci_high")
                )
            rows.append(
                {
                    "panel": panel,
                    "quantity": quantity,
                    "method": entry["method"],
                    "estimate": estimate,
                    "ci_low": low,
                    "ci_high": high,
                }
            )
    return rows


def _pareto_rows(
    fronts: list[ParetoFront], decisions: list[MethodDecisions], evaluations: list[Evaluation]
) -> list[Row]:
    rows: list[Row] = []
    for task, front in enumerate(fronts):
        rows.extend(
            {
                "task": task,
                "kind": "front",
                "method": "NSGA-II front",
                "total_energy_j": float(energy),
                "rate_bps": float(rate),
                "reward": float(reward),
                "gain": float(gain),
            }
            for energy, rate, reward, gain in zip(
                front.total_energy_j, front.rate_bps, front.reward, front.gain, strict=True
            )
        )
        for decision, evaluation in zip(decisions, evaluations, strict=True):
            energy = float(evaluation.total_energy_j[task])
            rate = float(evaluation.rate_bps[task])
            cheaper, faster = front.total_energy_j <= energy, front.rate_bps >= rate
            better = (front.total_energy_j < energy) | (front.rate_bps > rate)
            dominated = cheaper & faster & better
            rows.append(
                {
                    "task": task,
                    "kind": "method",
                    "method": decision.method,
                    "total_energy_j": energy,
                    "rate_bps": rate,
                    "reward": float(evaluation.reward[task]),
                    "gain": float(evaluation.gain[task]),
                    "violated_pairs": float(evaluation.violated_pairs[task]),
                    "front_rate_bps": float(front.rate_bps[cheaper].max())
                    if cheaper.any()
                    else math.nan,
                    "front_energy_j": float(front.total_energy_j[faster].min())
                    if faster.any()
                    else math.nan,
                    "dominated": int(dominated.any()),
                }
            )
    return rows


def _reference(results: Mapping[str, list[SearchResult]]) -> list[SearchResult]:
    """Per task the better optimiser result: feasible first, then the higher reward."""
    return [
        max(candidates, key=lambda result: (result.feasible, result.reward))
        for candidates in zip(*(results[name] for name in _OPTIMISERS), strict=True)
    ]


def optimality_gap_study(
    config: OptimalityGapConfig,
    runs: Mapping[str, Path] | None = None,
    progress: bool = False,
) -> OptimalityGapStudy:
    """Run the study.

    Args:
        config: tasks, budgets (a preset of :data:`OPTIMALITY_GAP_PRESETS`).
        runs: label -> trained run directory (read only); each must share the study's scenario.
        progress: show progress bars of the optimisers.

    Raises:
        ValueError: a run that is not a run directory or was trained on another scenario.
    """
    runs = dict(runs or {})
    scenario = config.scenario
    tasks = evaluation_tasks(config)
    repeats = config.latency_repeats
    decisions = [
        MethodDecisions(
            method=START,
            kind="start",
            actions=start_actions(tasks, scenario).numpy(),
            latency_ms_per_task=math.nan,
        ),
        *(_baseline_decisions(name, scenario, tasks, repeats) for name in config.baselines),
        *(
            _run_decisions(label, Path(path), scenario, tasks, repeats)
            for label, path in runs.items()
        ),
    ]
    objective = BatchObjective(tasks, scenario)
    logger.info("optimising %d tasks of N = %d UAVs", config.tasks, config.num_uavs)
    results = {
        "CMA-ES": cmaes_search(objective, config.cmaes, progress=progress),
        "DE": de_search(objective, config.de, progress=progress),
    }
    decisions += [_optimiser_decisions(results[name]) for name in _OPTIMISERS]
    index = np.arange(config.tasks)
    evaluations = [
        objective(decision.actions.reshape(config.tasks, -1), index) for decision in decisions
    ]
    best = _reference(results)
    reference = objective(np.stack([result.actions.reshape(-1) for result in best]), index)
    task_rows = _task_rows(decisions, evaluations, reference, config.energy_floor_j)
    summary = _summary_rows(decisions, task_rows)
    fronts: list[ParetoFront] = []
    if config.pareto_tasks:
        subset = Task(*(tensor[: config.pareto_tasks] for tensor in tasks))
        decided = np.stack([d.actions[: config.pareto_tasks] for d in decisions], axis=1)
        fronts = nsga2_front(
            BatchObjective(subset, scenario),
            config.nsga2,
            progress=progress,
            initial=decided.reshape(config.pareto_tasks, len(decisions), -1),
        )
    return OptimalityGapStudy(
        tasks=task_rows,
        summary=summary,
        figure=_figure_rows(summary),
        pareto=_pareto_rows(fronts, decisions, evaluations),
        config=config,
    )


def write_outputs(
    study: OptimalityGapStudy, out_dir: Path, runs: Mapping[str, Path] | None = None
) -> list[Path]:
    """Write the figures (PNG + CSV), the tables and the config; returns the paths written."""
    out_dir = Path(out_dir)
    config = study.config
    colors = palette_for([str(row["method"]) for row in study.summary])
    title = (
        f"Per-task optimality gap: N = {config.num_uavs} UAVs, {config.tasks} tasks; mean over "
        "tasks with 95 % bootstrap CI; optimiser = best of CMA-ES / DE per task"
    )
    paths = [
        *plot_bar_intervals(
            study.figure,
            out_dir / "optimality_gap.png",
            log_panels=(_PANELS[-1][1],),
            bar_origin={_PANELS[0][1]: 100.0, _PANELS[1][1]: 100.0},
            title=title,
            colors=colors,
        ),
        save_table_csv(study.summary, out_dir / "optimality_gap_table.csv"),
        save_table_csv(study.tasks, out_dir / "optimality_gap_tasks.csv"),
    ]
    if study.pareto:
        paths += plot_pareto_fronts(
            study.pareto,
            out_dir / "optimality_gap_pareto.png",
            title=f"Rate vs flight energy: NSGA-II fronts ({config.nsga2.budget} evaluations "
            f"per task) and every method's decision, N = {config.num_uavs}",
            colors=colors,
        )
    record = {
        "config": dataclasses.asdict(config),
        "runs": {label: str(path) for label, path in (runs or {}).items()},
    }
    config_path = out_dir / "optimality_gap_config.json"
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    return [*paths, config_path]
