"""Hover position errors (beyond the paper): at which error does structure stop paying?

Every UAV hovers at its commanded position plus an i.i.d. Gaussian error of ``sigma`` per axis
(:attr:`uavcb.scenario.Scenario.position_error_std_m`). On the optimality-gap study's seeded
tasks, each method decides once per task and its *expected* reward and rate are scored in
closed form (:class:`~uavcb.optimise.BatchObjective` with the scenario's error: the gain
becomes :func:`uavcb.physics.position.expected_gain_position`, the reward moves by
``w_1 (E[G] - G) / N``, the rate is the rate at ``E[G]``), for both synchronisation cases:

* ``open`` loop (phases steered from the nominal positions): the peak falls by
  ``rho^2 = exp(-k^2 sigma^2)`` for every formation, so at a few centimetres every array's gain
  tends to 1 whatever its shape;
* ``closed`` loop (phases re-aligned at the BS): the peak stays ``(sum I)^2``; only the
  radiated-power term moves, and the cross terms that make a compact cluster beat N fade.

Methods: stay (the start formation), LAA, RAA, the trained runs given as ``runs.LABEL=RUN_DIR``,
the error-free global reference (:func:`~uavcb.optimise.global_search` at sigma = 0,
then exposed to the error) and the *robust* global reference (the global search re-run for the
expected reward at each sigma and loop, the error-free reference among its starts:
:func:`~uavcb.optimise.robust.robust_references` without neighbours). Over tasks
the mean with a 95 % percentile-bootstrap interval. "Structure stops paying" at the smallest
sigma of the grid where the robust reference gains less than ``pays_threshold`` reward per
agent over stay (and, for the error-free cluster, where it falls below stay).

Outputs (``OUT/``): ``position_error.png/.csv`` (expected reward and rate vs sigma, one column
per loop), ``position_error_summary.csv`` (per loop the sigmas where structure stops paying)
and (by the runner) ``position_error_config.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uavcb.env.core import Task
from uavcb.evaluate import check_run_scenario
from uavcb.experiments.stats import summary_row
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import (
    TINY_GLOBAL_SEARCH,
    BatchObjective,
    GlobalSearchConfig,
    global_search,
    start_actions,
)
from uavcb.optimise.robust import (
    ERROR_FREE,
    ROBUST,
    decision_array,
    error_objective,
    robust_references,
)
from uavcb.physics.position import SYNC_LOOPS
from uavcb.plotting import (
    Rows,
    colors_for,
    column,
    gridded,
    methods_of,
    new_figure,
    save_figure,
    save_table_csv,
)
from uavcb.registry import label_of
from uavcb.runs import load_policy
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, check_positive

__all__ = [
    "PositionErrorConfig",
    "POSITION_ERROR_PRESETS",
    "PositionErrorResult",
    "position_error_study",
    "POSITION_ERROR",
]

Array = np.ndarray
START = "stay"
_STATISTICS = ("mean", "ci_low", "ci_high")


@dataclass(frozen=True, kw_only=True)
class PositionErrorConfig:
    """Grid, tasks, methods and search budgets of the position-error study."""

    scenario: Scenario = field(default_factory=Scenario)
    """The scenario of the tasks: the paper's by default, any field by ``scenario.<key>=value``
    (``scenario.num_uavs=8``, ``scenario.channel.carrier_frequency_hz=915e6``); its hover
    error is the study's grid (``sigmas_m``, ``syncs``). Trained runs must share it."""
    tasks: int = 12
    """Evaluation tasks T (the optimality-gap study's, from ``task_seed``)."""
    task_seed: int = 31415
    """Seed of the evaluation tasks."""
    sigmas_m: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.05, 0.5, 2.0)
    """Per-axis standard deviations of the hover error [m], each >= 0."""
    syncs: tuple[str, ...] = SYNC_LOOPS
    """Synchronisation cases ('open', 'closed'; :mod:`uavcb.physics.position`)."""
    baselines: tuple[str, ...] = ("laa", "raa")
    """Geometric baselines."""
    runs: dict[str, str] = field(default_factory=dict)
    """Trained runs, label -> run directory (each must share the study's scenario)."""
    global_search: GlobalSearchConfig = field(default_factory=GlobalSearchConfig)
    """The error-free global reference's search (per task)."""
    robust_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(budget=8_000, restarts=2)
    )
    """The robust reference's search at each sigma > 0 and loop (per task)."""
    pays_threshold: float = 0.5
    """Reward per agent over stay below which structure no longer pays."""

    def __post_init__(self) -> None:
        check_int(self, "tasks")
        check_int(self, "task_seed", minimum=0)
        check_positive(self, "pays_threshold")
        if not self.sigmas_m or not all(math.isfinite(s) and s >= 0 for s in self.sigmas_m):
            raise ValueError(f"sigmas_m must be finite numbers >= 0, got {self.sigmas_m}")
        unknown = [sync for sync in self.syncs if sync not in SYNC_LOOPS]
        if unknown or not self.syncs:
            raise ValueError(f"syncs must name loops of {SYNC_LOOPS}, got {self.syncs}")


POSITION_ERROR_PRESETS: dict[str, PositionErrorConfig] = {
    "tiny": PositionErrorConfig(
        scenario=Scenario(num_uavs=3),
        tasks=3,
        sigmas_m=(0.0, 0.01, 0.5),
        global_search=TINY_GLOBAL_SEARCH,
        robust_search=TINY_GLOBAL_SEARCH,
    ),
    "quick": PositionErrorConfig(),
    "paper": PositionErrorConfig(
        tasks=32,
        sigmas_m=(0.0, 0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1, 0.5, 1.0, 2.0),
        global_search=GlobalSearchConfig(budget=100_000, restarts=6),
        robust_search=GlobalSearchConfig(budget=30_000),
    ),
}
"""Presets: ``tiny`` (tests, N = 3), ``quick`` (N = 16, 12 tasks, 7 sigmas, 3e4 evaluations
for the error-free reference and 8e3 per robust search) and ``paper`` (32 tasks, 12 sigmas)."""


@dataclass(frozen=True)
class PositionErrorResult:
    """Expected outcomes per method, loop and sigma."""

    rows: list[Row]
    """Per method, sync, sigma_m: reward and rate_bps (mean, ci_low, ci_high over tasks), gain
    mean and reward over stay."""
    summary: list[Row]
    """Per sync: the smallest sigma where the robust reference gains < ``pays_threshold``
    over stay, where the error-free reference falls below stay, and the robust and error-free
    advantages over stay at sigma = 0 and at the grid's largest sigma."""
    config: PositionErrorConfig
    """The study's configuration."""


def _policy_actions(name: str, scenario: Scenario, tasks: Task) -> Array:
    """``[T, 4N]`` deterministic absolute actions of a baseline or run on ``tasks``, deployed
    through the C5 safety layer."""
    policy = load_policy(name, scenario=scenario) if name in ("laa", "raa") else load_policy(name)
    check_run_scenario(name, name, policy.config.scenario, scenario)
    return policy.absolute_actions(tasks, deployed=True).flatten(start_dim=-2).numpy()


def position_error_study(
    config: PositionErrorConfig, progress: bool = False
) -> PositionErrorResult:
    """Run the study (see the module docstring)."""
    scenario = config.scenario.with_(position_error_std_m=0.0)  # the grid sets the error
    tasks = study_task_set(scenario, config.tasks, config.task_seed)
    index = np.arange(config.tasks)
    fixed = {START: start_actions(tasks, scenario).flatten(start_dim=-2).numpy()}
    fixed |= {label_of(name): _policy_actions(name, scenario, tasks) for name in config.baselines}
    fixed |= {label: _policy_actions(path, scenario, tasks) for label, path in config.runs.items()}
    nominal = global_search(BatchObjective(tasks, scenario), config.global_search, progress)
    fixed[ERROR_FREE] = decision_array(nominal)
    points = [(sigma, sync) for sync in config.syncs for sigma in config.sigmas_m]
    robust = robust_references(
        tasks, scenario, points, fixed[ERROR_FREE], config.robust_search, progress=progress
    )
    rows: list[Row] = []
    for (sigma, sync), robust_actions in zip(points, robust, strict=True):
        objective = error_objective(tasks, scenario, (sigma, sync))
        decided = fixed | {ROBUST: robust_actions}
        stay = objective(decided[START], index).reward
        for method, actions in decided.items():
            evaluation = objective(actions, index)
            reward = summary_row(evaluation.reward)
            rate = summary_row(evaluation.rate_bps)
            rows.append(
                {
                    "method": method,
                    "sync": sync,
                    "sigma_m": sigma,
                    **{f"reward_{k}": float(reward[k]) for k in _STATISTICS},
                    **{f"rate_bps_{k}": float(rate[k]) for k in _STATISTICS},
                    "gain_mean": float(evaluation.gain.mean()),
                    "reward_over_stay": float((evaluation.reward - stay).mean()),
                    "violated_pairs_mean": float(evaluation.violated_pairs.mean()),
                }
            )
    return PositionErrorResult(rows=rows, summary=_summary(rows, config), config=config)


def _summary(rows: list[Row], config: PositionErrorConfig) -> list[Row]:
    def over_stay(method: str, sync: str) -> list[tuple[float, float]]:
        return [
            (float(r["sigma_m"]), float(r["reward_over_stay"]))
            for r in rows
            if r["method"] == method and r["sync"] == sync
        ]

    summary: list[Row] = []
    for sync in config.syncs:
        robust, nominal = over_stay(ROBUST, sync), over_stay(ERROR_FREE, sync)
        summary.append(
            {
                "sync": sync,
                "robust_stops_paying_sigma_m": next(
                    (s for s, gain in robust if gain < config.pays_threshold), math.nan
                ),
                "error_free_below_stay_sigma_m": next(
                    (s for s, gain in nominal if gain < 0), math.nan
                ),
                "robust_over_stay_at_0": robust[0][1],
                "robust_over_stay_at_max": robust[-1][1],
                "error_free_over_stay_at_max": nominal[-1][1],
                "sigma_max_m": robust[-1][0],
            }
        )
    return summary


def plot_position_error(
    rows: Rows, png_path: str | Path, *, title: str | None = None
) -> tuple[Path, Path]:
    """Expected reward (top) and rate (bottom) against the hover error sigma, one column per
    synchronisation loop, one line per method with its 95 % interval as a band.

    Args:
        rows: columns ``method``, ``sync``, ``sigma_m`` [m], ``reward_mean``,
            ``reward_ci_low``, ``reward_ci_high``, ``rate_bps_mean``, ``rate_bps_ci_low``,
            ``rate_bps_ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    syncs = list(dict.fromkeys(str(row["sync"]) for row in rows))
    methods = methods_of(rows)
    colors = colors_for(methods)
    figure = new_figure(5.2 * len(syncs) + 0.6, 7.4)
    grid = figure.subplots(2, len(syncs), squeeze=False, sharex=True)
    positive = [float(r["sigma_m"]) for r in rows if float(r["sigma_m"]) > 0]
    linear_below = min(positive) if positive else 1e-3
    for col, sync in enumerate(syncs):
        for row_index, (quantity, scale, label) in enumerate(
            (
                ("reward", 1.0, "Expected reward per agent"),
                ("rate_bps", 1e-6, "Rate at the expected gain (Mbit/s)"),
            )
        ):
            axes = grid[row_index, col]
            gridded(axes)
            for method in methods:
                mine = [r for r in rows if r["method"] == method and r["sync"] == sync]
                sigma = column(mine, "sigma_m")
                axes.plot(
                    sigma,
                    [v * scale for v in column(mine, f"{quantity}_mean")],
                    color=colors[method],
                    marker="o",
                    markersize=3.5,
                    linewidth=1.4,
                    label=method,
                )
                axes.fill_between(
                    sigma,
                    [v * scale for v in column(mine, f"{quantity}_ci_low")],
                    [v * scale for v in column(mine, f"{quantity}_ci_high")],
                    color=colors[method],
                    alpha=0.12,
                    linewidth=0,
                )
            axes.set_xscale("symlog", linthresh=linear_below)
            axes.set_ylabel(label)
            if row_index == 0:
                axes.set_title(f"{sync} loop", fontsize=10)
            else:
                axes.set_xlabel(r"Hover error per axis $\sigma$ (m)")
    grid[0, -1].legend(loc="best", fontsize=7.5)
    if title:
        figure.suptitle(title, fontsize=10)
    return save_figure(figure, rows, png_path)


_COLUMNS = (
    Column("method", "method"),
    Column("sync", "sync"),
    Column("sigma (m)", "sigma_m", 1.0, ".3g"),
    Column("reward", "reward_mean", 1.0, ".2f"),
    Column("over stay", "reward_over_stay", 1.0, "+.2f"),
    Column("rate (bit/s)", "rate_bps_mean", 1.0, ".4e"),
    Column("gain", "gain_mean", 1.0, ".2f"),
)
_SUMMARY_COLUMNS = (
    Column("sync", "sync"),
    Column("robust < threshold at sigma (m)", "robust_stops_paying_sigma_m", 1.0, ".3g"),
    Column("error-free < stay at sigma (m)", "error_free_below_stay_sigma_m", 1.0, ".3g"),
    Column("robust over stay at 0", "robust_over_stay_at_0", 1.0, "+.2f"),
    Column("at sigma max", "robust_over_stay_at_max", 1.0, "+.2f"),
)


class PositionError(Study[PositionErrorConfig, PositionErrorResult]):
    """The position-error study (module docstring)."""

    def compute(
        self, config: PositionErrorConfig, runs: TrainedRuns, context: StudyContext
    ) -> PositionErrorResult:
        return position_error_study(config, progress=context.progress)

    def write(self, result: PositionErrorResult, out_dir: Path) -> list[Path]:
        out_dir = Path(out_dir)
        config = result.config
        paths = plot_position_error(
            result.rows,
            out_dir / "position_error.png",
            title=f"Hover position error: N = {config.scenario.num_uavs}, {config.tasks} tasks, "
            "mean over tasks with 95 % bootstrap CI (closed-form expectation)",
        )
        return [*paths, save_table_csv(result.summary, out_dir / "position_error_summary.csv")]

    def table(self, result: PositionErrorResult) -> str:
        config = result.config
        return (
            f"Expected reward under hover position error (N = {config.scenario.num_uavs}, "
            f"{config.tasks} tasks, mean over tasks):\n"
            + format_table(result.rows, _COLUMNS)
            + f"\nWhere structure stops paying (robust gain over stay < {config.pays_threshold}):\n"
            + format_table(result.summary, _SUMMARY_COLUMNS)
        )


POSITION_ERROR = PositionError(
    name="position-error",
    description="expected reward and rate of stay, LAA/RAA, runs (runs.LABEL=RUN_DIR) and the "
    "error-free and robust global references under Gaussian hover error (open/closed loop)",
    presets=POSITION_ERROR_PRESETS,
)
"""Beyond the paper: hover position errors."""
