"""Optimality gap (beyond the paper): learned policies against per-task optimisation.

The paper argues that solving each task's optimisation problem (UCBMOP, paper Eq.
optimization_problem_1..6) is too slow and that MADRL learns a good trade-off instead; it never
measures how far the learned policies are from what per-task optimisation reaches. Here, on a
fixed seeded set of evaluation tasks of the paper scenario (random starts, BS 1-10 km away), every
method decides once per task:

* the geometric baselines LAA and RAA, and every given trained run (deterministic actions);
* the registered stay baseline (the start formation: nobody flies, I = 1);
* the per-task optimisers of :mod:`uavcb.optimise`, all maximising the same scalarised
  reward the learners see (mean over agents of the env's reward): the *local* search, CMA-ES
  (small steps) and differential evolution (narrow initial spread) started at stay / LAA, which
  find the best decision near staying; and the *global* search
  (:func:`uavcb.optimise.global_search`), a multi-start search from stay, LAA, RAA,
  compact clusters of several shapes and spacings and random starts, with restarting CMA-ES, a
  wide DE and a polish, which finds the compact clusters a few wavelengths apart whose negative
  cross terms raise the gain above N.

A policy's decisions are deployed through the C5 safety layer
(:func:`uavcb.env.safety.separate_actions`, the policy's env config's
:attr:`~uavcb.env.core.EnvConfig.safety`); ``violated_pairs_decided`` counts the pairs the
decisions broke before it and ``safety_energy_j`` the flight energy it added. All decisions are
scored in one float64 environment. Two references per task: the *global* reference (the global
search's best feasible decision; per task it records the start its winner descends from and the
stage that found it) and the *local* reference (the better of CMA-ES and DE, feasible first,
then reward). Per method and task the reward as a percentage of both, the rate as a percentage
of the global reference's, the energy [J], its percentage of the global reference's energy
(undefined, and left out, for tasks where it spends less than ``energy_floor_j``), the reward
gap and the excess energy to the global reference; over tasks the mean with a 95 %
percentile-bootstrap interval
(:func:`uavcb.experiments.stats.summary_row`, tasks resampled). Decision latency per task:
a policy's deterministic forward pass (:func:`uavcb.evaluate.decision_latency_ms`, one task
alone and per task in a batch of all tasks), an optimiser's wall time per task (CMA-ES runs all
tasks in one batch, so its time is shared; DE runs them one by one).

For the first few tasks NSGA-II (:func:`uavcb.optimise.nsga2_front`) gives the Pareto
front of rate against flight energy, with every method's (energy, rate) point beside it and the
best rate the front reaches without spending more energy than the method (and the least energy
it needs for the method's rate). Every method's decision is in NSGA-II's initial population, so
the front is the best known one: a feasible decision lies on it or is dominated by it.

Outputs (``OUT/``): ``optimality_gap.png/.csv`` (bars with intervals, tidy rows),
``optimality_gap_table.csv`` (one row per method), ``optimality_gap_tasks.csv`` (every method
on every task), ``optimality_gap_references.csv`` (per task the global and the local reference,
the global winner's start and stage), ``optimality_gap_formations.png/.csv`` (the global
reference's formations), ``optimality_gap_pareto.png/.csv`` and (by the runner)
``optimality_gap_config.json``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uavcb.baselines.geometric import check_formations
from uavcb.env.core import Task
from uavcb.evaluate import MethodDecisions, baseline_decisions, run_decisions
from uavcb.experiments.stats import summary_row
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import (
    TINY_GLOBAL_SEARCH,
    BatchObjective,
    CMAESConfig,
    DEConfig,
    Evaluation,
    GlobalSearchConfig,
    GlobalSearchResult,
    NSGA2Config,
    ParetoFront,
    SearchResult,
    cmaes_search,
    de_search,
    global_search,
    nsga2_front,
)
from uavcb.optimise.robust import decision_array
from uavcb.plotting import (
    Rows,
    colors_for,
    column,
    finish_figure,
    grid_shape,
    gridded,
    methods_of,
    new_figure,
    palette_for,
    plot_interval_estimates,
    save_table_csv,
)
from uavcb.plotting.formations import plot_formations_top_view
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, check_positive

__all__ = [
    "OptimalityGapConfig",
    "OPTIMALITY_GAP_PRESETS",
    "OptimalityGapResult",
    "optimality_gap_study",
]

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

START = "stay"
"""Registry name of the start formation's baseline (nobody flies, uniform excitation)."""
GLOBAL = "global"
"""Label of the global reference (:func:`uavcb.optimise.global_search`), what the
percentages are relative to."""
_LOCAL_OPTIMISERS = ("CMA-ES", "DE")
"""The local search; per task the better of them is the local reference."""
_QUANTITIES = (
    "reward_pct",
    "reward_pct_local",
    "rate_pct",
    "energy_pct",
    "reward",
    "rate_bps",
    "total_energy_j",
    "reward_gap",
    "energy_excess_j",
    "violated_pairs",
    "violated_pairs_decided",
    "safety_energy_j",
)
_PANELS = (
    ("reward_pct", "reward (% of global reference)"),
    ("rate_pct", "rate (% of global reference)"),
    ("total_energy_j", "flight energy (J)"),
    ("latency_ms_per_task", "decision latency (ms per task, log)"),
)


@dataclass(frozen=True, kw_only=True)
class OptimalityGapConfig:
    """Tasks, methods and optimiser budgets of the optimality-gap study."""

    scenario: Scenario = field(default_factory=Scenario)
    """The scenario of the tasks: the paper's by default, any field by ``scenario.<key>=value``
    (``scenario.num_uavs=8``, ``scenario.channel.carrier_frequency_hz=915e6``; a nonzero
    ``scenario.position_error_std_m`` scores every decision by its expected reward under that
    hover error). Trained runs must share it (the hover error aside)."""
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
    global_search: GlobalSearchConfig = field(default_factory=GlobalSearchConfig)
    """The global reference's multi-start search (per task)."""
    nsga2: NSGA2Config = field(default_factory=lambda: NSGA2Config(budget=30_000))
    """NSGA-II budget and settings of the Pareto fronts (per task)."""
    pareto_tasks: int = 3
    """The first this many tasks get a Pareto front (0 = none)."""
    latency_repeats: int = 20
    """Forward passes averaged per policy latency measurement."""
    runs: dict[str, str] = field(default_factory=dict)
    """Trained runs compared, label -> run directory (read only; each must share the study's
    scenario), e.g. ``runs.HATRPO-UCB=runs/reproduce-quick/hatrpo-ucb-s0``."""
    energy_floor_j: float = 1.0
    """A reference spending less than this [J] counts as spending nothing: a method's energy is
    then no percentage of it (``energy_pct`` NaN, the task left out of that mean)."""

    def __post_init__(self) -> None:
        check_int(self, "tasks", "latency_repeats")
        check_int(self, "task_seed", "pareto_tasks", minimum=0)
        check_positive(self, "energy_floor_j")
        if self.pareto_tasks > self.tasks:
            raise ValueError(
                f"pareto_tasks must be <= tasks ({self.tasks}), got {self.pareto_tasks}"
            )
        check_formations(self, "baselines")


OPTIMALITY_GAP_PRESETS: dict[str, OptimalityGapConfig] = {
    "tiny": OptimalityGapConfig(
        scenario=Scenario(num_uavs=3),
        tasks=4,
        cmaes=CMAESConfig(budget=400, population=12),
        de=DEConfig(budget=400, population=20),
        global_search=TINY_GLOBAL_SEARCH,
        nsga2=NSGA2Config(budget=400, population=20),
        pareto_tasks=2,
        latency_repeats=3,
    ),
    "quick": OptimalityGapConfig(),
    "paper": OptimalityGapConfig(
        tasks=32,
        cmaes=CMAESConfig(budget=400_000, population=32),
        de=DEConfig(budget=400_000),
        global_search=GlobalSearchConfig(budget=200_000, restarts=6),
        nsga2=NSGA2Config(budget=100_000, population=200),
        pareto_tasks=4,
        latency_repeats=50,
    ),
}
"""Presets: ``tiny`` (tests, N = 3, seconds), ``quick`` (N = 16, 12 tasks, 1e5 evaluations per
task and optimiser, minutes on one core) and ``paper`` (32 tasks, 4e5 evaluations)."""


# ----------------------------------------------------------------------------- decisions
def _optimiser_decisions(results: list[SearchResult]) -> MethodDecisions:
    return MethodDecisions(
        method=results[0].method,
        kind="optimiser",
        actions=np.stack([result.actions for result in results]),
        latency_ms_per_task=float(np.mean([result.wall_time_s for result in results])) * 1e3,
    )


# ----------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class OptimalityGapResult:
    """Every method on every task, the statistics over tasks and the Pareto fronts."""

    tasks: list[Row]
    """Per task and method: reward, rate_bps, total_energy_j, gain, violated_pairs (after the
    safety layer), violated_pairs_decided (before it), safety_energy_j (added by it) and, against
    the task's global reference, reward_pct, rate_pct, energy_pct (NaN where the reference
    spends less than ``energy_floor_j``), reward_gap (reference - method) and energy_excess_j
    (method - reference); against the local reference, reward_pct_local."""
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
    references: list[Row]
    """Per task: the global and the local reference's reward, rate, energy and gain, the
    global winner's ``start`` and ``stage`` (:class:`~uavcb.optimise.GlobalSearchResult`)
    and its advantage over the local reference and over stay."""
    formations: list[Row]
    """The global reference's formation of every task: task, uav, x_m, y_m, z_m (relative to
    the formation's centroid), weight, bs_azimuth_rad (seen from the centroid)."""
    config: OptimalityGapConfig
    """The study's configuration."""


def _task_rows(
    decisions: list[MethodDecisions],
    evaluations: list[Evaluation],
    decided: list[Evaluation],
    reference: Evaluation,
    local: Evaluation,
    energy_floor_j: float,
) -> list[Row]:
    rows: list[Row] = []
    for decision, evaluation, before in zip(decisions, evaluations, decided, strict=True):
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
                    "violated_pairs_decided": float(before.violated_pairs[task]),
                    "safety_energy_j": float(energy - before.total_energy_j[task]),
                    "reward_pct": float(100.0 * evaluation.reward[task] / reference.reward[task]),
                    "reward_pct_local": float(100.0 * evaluation.reward[task] / local.reward[task]),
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
            stats = summary_row(values) if values.size else {}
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


def _local_reference(results: Mapping[str, list[SearchResult]]) -> list[SearchResult]:
    """Per task the better local optimiser result: feasible first, then the higher reward."""
    return [
        max(candidates, key=lambda result: (result.feasible, result.reward))
        for candidates in zip(*(results[name] for name in _LOCAL_OPTIMISERS), strict=True)
    ]


def _reference_rows(
    best: list[GlobalSearchResult], local: list[SearchResult], start: Evaluation
) -> list[Row]:
    return [
        {
            "task": task,
            "global_reward": g.reward,
            "local_reward": loc.reward,
            "global_minus_local": g.reward - loc.reward,
            "global_minus_stay": g.reward - float(start.reward[task]),
            "global_pct_of_local": 100.0 * g.reward / loc.reward,
            "global_gain": g.gain,
            "local_gain": loc.gain,
            "global_rate_bps": g.rate_bps,
            "global_energy_j": g.total_energy_j,
            "global_violated_pairs": g.violated_pairs,
            "global_start": g.start,
            "global_stage": g.stage,
        }
        for task, (g, loc) in enumerate(zip(best, local, strict=True))
    ]


def _formation_rows(best: list[GlobalSearchResult], tasks: Task, scenario: Scenario) -> list[Row]:
    low = np.asarray(scenario.box_low)
    span = np.asarray(scenario.box_high) - low
    rows: list[Row] = []
    for task, result in enumerate(best):
        positions = low + result.actions[:, :3] * span
        centred = positions - positions.mean(axis=0)
        bs = tasks.bs_position[task].cpu().numpy() - positions.mean(axis=0)
        azimuth = float(np.arctan2(bs[1], bs[0]))
        rows.extend(
            {
                "task": task,
                "uav": uav,
                "x_m": float(x),
                "y_m": float(y),
                "z_m": float(z),
                "weight": float(result.actions[uav, 3]),
                "bs_azimuth_rad": azimuth,
            }
            for uav, (x, y, z) in enumerate(centred)
        )
    return rows


def optimality_gap_study(
    config: OptimalityGapConfig, progress: bool = False
) -> OptimalityGapResult:
    """Run the study.

    Args:
        config: tasks, budgets and the runs compared (a preset of
            :data:`OPTIMALITY_GAP_PRESETS` with its overrides).
        progress: show progress bars of the optimisers.

    Raises:
        ValueError: a run that is not a run directory or was trained on another scenario.
    """
    runs = config.runs
    scenario = config.scenario
    tasks = study_task_set(config.scenario, config.tasks, config.task_seed)
    repeats = config.latency_repeats
    decisions = [
        baseline_decisions(START, "start", scenario, tasks, repeats),
        *(
            baseline_decisions(name, "formation", scenario, tasks, repeats)
            for name in config.baselines
        ),
        *(
            run_decisions(label, Path(path), scenario, tasks, repeats)
            for label, path in runs.items()
        ),
    ]
    objective = BatchObjective(tasks, scenario)
    logger.info("optimising %d tasks of N = %d UAVs", config.tasks, config.scenario.num_uavs)
    results: dict[str, list[SearchResult]] = {
        "CMA-ES": cmaes_search(objective, config.cmaes, progress=progress),
        "DE": de_search(objective, config.de, progress=progress),
    }
    given = {d.method: d.actions.reshape(config.tasks, -1) for d in decisions}
    given |= {name: np.stack([r.actions.reshape(-1) for r in results[name]]) for name in results}
    best = global_search(objective, config.global_search, progress=progress, initial=given)
    results[GLOBAL] = list(best)
    decisions += [_optimiser_decisions(results[name]) for name in (*_LOCAL_OPTIMISERS, GLOBAL)]
    index = np.arange(config.tasks)
    evaluations = [
        objective(decision.actions.reshape(config.tasks, -1), index) for decision in decisions
    ]
    before_safety = [
        evaluation
        if decision.decided is None
        else objective(decision.decided.reshape(config.tasks, -1), index)
        for decision, evaluation in zip(decisions, evaluations, strict=True)
    ]
    local_best = _local_reference(results)
    reference = evaluations[-1]
    local = objective(decision_array(local_best), index)
    task_rows = _task_rows(
        decisions, evaluations, before_safety, reference, local, config.energy_floor_j
    )
    summary = _summary_rows(decisions, task_rows)
    fronts: list[ParetoFront] = []
    if config.pareto_tasks:
        subset = tasks.map(lambda tensor: tensor[: config.pareto_tasks])
        decided = np.stack([d.actions[: config.pareto_tasks] for d in decisions], axis=1)
        fronts = nsga2_front(
            BatchObjective(subset, scenario),
            config.nsga2,
            progress=progress,
            initial=decided.reshape(config.pareto_tasks, len(decisions), -1),
        )
    return OptimalityGapResult(
        tasks=task_rows,
        summary=summary,
        figure=_figure_rows(summary),
        pareto=_pareto_rows(fronts, decisions, evaluations),
        references=_reference_rows(best, local_best, evaluations[0]),
        formations=_formation_rows(best, tasks, scenario),
        config=config,
    )


def _formation_titles(references: Rows) -> dict[str, str]:
    """Task -> title of its formation's panel: the global reference's gain, its reward above
    stay's and the start it descends from."""
    return {
        str(row["task"]): f"task {int(row['task'])}: G = {float(row['global_gain']):.1f}, "
        f"+{float(row['global_minus_stay']):.1f} vs stay\n{row['global_start']}"
        for row in references
    }


# ----------------------------------------------------------------------------- figures


def plot_pareto_fronts(
    rows: Rows,
    png_path: str | Path,
    *,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Pareto fronts of rate against flight energy, one panel per task, with method points.

    Args:
        rows: columns ``task``, ``kind`` (``front`` or ``method``), ``method``,
            ``total_energy_j`` [J] and ``rate_bps`` [bit/s]; front rows of a task are its
            non-dominated points; method rows may carry ``violated_pairs`` (> 0: drawn hollow,
            the point breaks d_min and is not comparable with the feasible front).
        png_path: where to save the PNG; the CSV goes beside it.
        title: figure title.
        colors: method -> colour; others take :data:`~uavcb.plotting.style.PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    tasks = list(dict.fromkeys(int(row["task"]) for row in rows))
    points = [row for row in rows if row["kind"] == "method"]
    methods = methods_of(points)
    palette = colors_for(methods, colors)
    markers = dict(zip(methods, ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">"), strict=False))
    nrows, ncols = grid_shape(len(tasks), 3)
    figure = new_figure(4.2 * ncols + 0.4, 3.6 * nrows + 1.0)
    grid = figure.subplots(nrows, ncols, squeeze=False).ravel()
    for axes, task in zip(grid, tasks, strict=False):
        gridded(axes)
        front = sorted(
            (row for row in rows if row["task"] == task and row["kind"] == "front"),
            key=lambda row: float(row["total_energy_j"]),
        )
        axes.plot(
            column(front, "total_energy_j"),
            [rate / 1e6 for rate in column(front, "rate_bps")],
            color="0.2",
            marker=".",
            markersize=3.5,
            linewidth=1.2,
            drawstyle="steps-post",
            label="NSGA-II Pareto front",
        )
        for row in points:
            if row["task"] != task:
                continue
            method = str(row["method"])
            violates = float(row.get("violated_pairs", 0.0)) > 0
            axes.plot(
                float(row["total_energy_j"]),
                float(row["rate_bps"]) / 1e6,
                linestyle="none",
                marker=markers.get(method, "o"),
                markersize=7,
                markerfacecolor="none" if violates else palette[method],
                markeredgecolor="black",
                markeredgewidth=0.6,
                alpha=0.9,
                label=method,
            )
        axes.set_xlabel("Flight energy of the swarm (J)")
        axes.set_ylabel("Transmission rate (Mbit/s)")
        axes.set_title(f"Task {task}", fontsize=9.5)
    for axes in grid[len(tasks) :]:
        axes.set_visible(False)
    entries = dict(zip(*reversed(grid[0].get_legend_handles_labels()), strict=True))
    proxies = {method: palette[method] for method in methods}  # filled, whatever task 0 shows
    if any(float(row.get("violated_pairs", 0.0)) > 0 for row in points):
        proxies["hollow: violates d_min (C5)"] = "none"
    for label, face in proxies.items():
        (entries[label],) = grid[0].plot(
            [],
            [],
            linestyle="none",
            marker=markers.get(label, "o"),
            markersize=7,
            markerfacecolor=face,
            markeredgecolor="black",
            markeredgewidth=0.6,
        )
    return finish_figure(figure, rows, png_path, entries, 4.2 * ncols, title, title_size=9.5)


# ----------------------------------------------------------------------------- the study

_SUMMARY_COLUMNS = (
    Column("method", "method"),
    Column("reward (% global)", "reward_pct_mean", 1.0, ".2f"),
    Column("95 % CI", "reward_pct_ci_low", 1.0, ".2f"),
    Column("", "reward_pct_ci_high", 1.0, ".2f"),
    Column("reward (% local)", "reward_pct_local_mean", 1.0, ".2f"),
    Column("rate (% global)", "rate_pct_mean", 1.0, ".2f"),
    Column("energy (J)", "total_energy_j_mean", 1.0, ".0f"),
    Column("energy (% global)", "energy_pct_mean", 1.0, ".4g"),
    Column("reward", "reward_mean", 1.0, ".3f"),
    Column("violations decided", "violated_pairs_decided_mean", 1.0, ".2f"),
    Column("flown", "violated_pairs_mean", 1.0, ".2f"),
    Column("safety energy (J)", "safety_energy_j_mean", 1.0, ".3g"),
    Column("latency (ms/task)", "latency_ms_per_task", 1.0, ".3g"),
)


class OptimalityGap(Study[OptimalityGapConfig, OptimalityGapResult]):
    """The optimality-gap study (module docstring)."""

    def compute(
        self, config: OptimalityGapConfig, runs: TrainedRuns, context: StudyContext
    ) -> OptimalityGapResult:
        return optimality_gap_study(config, progress=context.progress)

    def write(self, result: OptimalityGapResult, out_dir: Path) -> list[Path]:
        """Write the figures (PNG + CSV), the tables and the config; returns the paths written."""
        out_dir = Path(out_dir)
        config = result.config
        colors = palette_for([str(row["method"]) for row in result.summary])
        title = (
            f"Per-task optimality gap: N = {config.scenario.num_uavs} UAVs, {config.tasks} tasks; "
            "mean over tasks with 95 % bootstrap CI; global reference = best of a multi-start "
            "search per task"
        )
        paths = [
            *plot_interval_estimates(
                result.figure,
                out_dir / "optimality_gap.png",
                bar="estimate",
                origins={_PANELS[0][1]: 100.0, _PANELS[1][1]: 100.0},
                log_panels=(_PANELS[-1][1],),
                title=title,
                colors=colors,
            ),
            save_table_csv(result.summary, out_dir / "optimality_gap_table.csv"),
            save_table_csv(result.tasks, out_dir / "optimality_gap_tasks.csv"),
            save_table_csv(result.references, out_dir / "optimality_gap_references.csv"),
            *plot_formations_top_view(
                result.formations,
                out_dir / "optimality_gap_formations.png",
                panel="task",
                bs_azimuth_rad={
                    str(row["task"]): float(row["bs_azimuth_rad"]) for row in result.formations
                },
                centred=True,
                titles=_formation_titles(result.references),
                title=f"Global reference formations (N = {config.scenario.num_uavs}), centred "
                "on each "
                "formation's centroid; arrow: toward the BS",
            ),
        ]
        if result.pareto:
            paths += plot_pareto_fronts(
                result.pareto,
                out_dir / "optimality_gap_pareto.png",
                title=f"Rate vs flight energy: NSGA-II fronts ({config.nsga2.budget} evaluations "
                f"per task) and every method's decision, N = {config.scenario.num_uavs}",
                colors=colors,
            )
        return paths

    def table(self, result: OptimalityGapResult) -> str:
        config = result.config
        return (
            f"Optimality gap on {config.tasks} tasks (N = {config.scenario.num_uavs}): mean "
            "over tasks "
            "with 95 % bootstrap CI. Global reference: per task the best of a multi-start search "
            "(stay, LAA, RAA, compact clusters, random starts; restarting CMA-ES, wide DE, polish; "
            f"{config.global_search.budget} evaluations per task). Local reference: per task the "
            "better of CMA-ES and DE started at stay / LAA with small steps "
            f"({config.cmaes.budget} / {config.de.budget} evaluations), the best decision near "
            "staying:\n" + format_table(result.summary, _SUMMARY_COLUMNS)
        )


OPTIMALITY_GAP = OptimalityGap(
    name="optimality-gap",
    description="LAA/RAA and trained runs (runs.LABEL=RUN_DIR) against a global (multi-start) "
    "and a local (CMA-ES, DE near stay) per-task reference, with NSGA-II rate-energy fronts",
    presets=OPTIMALITY_GAP_PRESETS,
)
"""Learned policies against per-task optimisation."""
