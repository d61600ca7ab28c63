"""Learning studies: a grid of training runs over seeds, their learning-curve figures and the
outputs a figure or table needs beyond curves.

:func:`learning_study` makes a :class:`~uavcb.experiments.study.Study` from data: the grid of
variants (from the study's module), its learning-curve figures and, where needed, a function
writing further outputs (mission tables, formations). Its config is a :class:`LearningConfig`:
a budget preset of :data:`uavcb.experiments.sweep.PRESETS` (``tiny``, ``quick``, ``paper``) and
the number of seeds. The cells go into one sweep ``<runs_dir>/reproduce-<budget>/`` shared by
every learning study, so a run needed twice is trained once and an interrupted reproduction
resumes. Figures are ``<out>/<stem>.png`` with ``<stem>.csv`` beside it, plus ``sources.csv``
(which run fed which variant). Curves are the mean over seeds with a 95 % percentile-bootstrap
band; ``<stem>_final.*`` gives the final value's mean and IQM with their intervals.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

from uavcb.experiments.stats import CurveFigure, Row, curve_rows, final_rows
from uavcb.experiments.study import Study, StudyContext
from uavcb.experiments.sweep import (
    PRESETS,
    Cell,
    Sweep,
    SweepReport,
    Variant,
    grid_cells,
    run_sweep,
)
from uavcb.plotting import (
    palette_for,
    plot_interval_estimates,
    save_table_csv,
)
from uavcb.plotting.curves import plot_learning_curves
from uavcb.registry import label_of
from uavcb.runs import baseline_like, evaluate_on_tasks, load_config
from uavcb.scenario import Scenario
from uavcb.tables import Column, format_table
from uavcb.validation import check_choice, check_int

__all__ = [
    "LearningConfig",
    "LearningResult",
    "Outputs",
    "learning_study",
    "scenario_of",
    "sweep_sources",
]

logger = logging.getLogger(__name__)

ExtraT = TypeVar("ExtraT")


@dataclass(frozen=True, kw_only=True)
class Outputs(Generic[ExtraT]):
    """What a learning study computes from its finished runs beyond learning curves."""

    compute: Callable[[Sequence[Variant], Mapping[str, Sequence[Path]]], ExtraT]
    """``compute(variants, runs by variant key)`` (e.g. every run flown on the mission)."""
    write: Callable[[ExtraT, Path], list[Path]]
    """Writes its files into the study's folder; returns them."""
    table: Callable[[ExtraT], str] = lambda extra: ""
    """Its printed summary."""


@dataclass(frozen=True, kw_only=True)
class LearningConfig:
    """The budget of a learning study."""

    budget: str = "quick"
    """Training budget: a preset of :data:`uavcb.experiments.sweep.PRESETS`."""
    seeds: int = 3
    """Seeds 0 .. seeds - 1 of every variant."""

    def __post_init__(self) -> None:
        check_choice(self, "budget", PRESETS)
        check_int(self, "seeds")

    @property
    def sweep_name(self) -> str:
        """The runs folder shared by every learning study of this budget."""
        return f"reproduce-{self.budget}"


LEARNING_PRESETS: dict[str, LearningConfig] = {
    name: LearningConfig(budget=name, seeds=PRESETS[name].seeds)
    for name in ("tiny", "quick", "paper")
}
"""The presets of every learning study: each budget with its default number of seeds."""


@dataclass(frozen=True)
class LearningResult:
    """The finished runs of a learning study's grid."""

    variants: tuple[Variant, ...]
    """The grid."""
    runs: dict[str, list[Path]]
    """Variant key -> finished run directories (seed order)."""
    sources: list[Row]
    """Which run fed which variant (``sources.csv``)."""
    report: SweepReport
    """What became of every cell."""
    finals: dict[str, list[Row]]
    """Figure stem -> final value per method (:func:`~uavcb.experiments.stats.final_rows`)."""
    extra: Any = None
    """What the study's :class:`Outputs` computed (``None`` without)."""
    references: dict[str, dict[str, float]] = field(default_factory=dict)
    """Figure stem -> baseline label -> its value of the figure's metric
    (:func:`reference_values`)."""


def _cells(variants: Sequence[Variant], config: LearningConfig) -> dict[str, list[Cell]]:
    return grid_cells(variants, PRESETS[config.budget], config.seeds)


def sweep_sources(
    variants: Sequence[Variant], cells: Mapping[str, list[Cell]], report: SweepReport
) -> list[Row]:
    """Which run fed which variant, and what became of it (``sources.csv``)."""
    results = report.by_name()
    return [
        {
            "key": variant.key,
            "method": variant.label,
            "seed": cell.seed,
            "cell": cell.name,
            "run_dir": results[cell.name].run_dir,
            "outcome": results[cell.name].outcome,
            "error": results[cell.name].error,
        }
        for variant in variants
        for cell in cells[variant.key]
    ]


def _final_plot_rows(rows: Sequence[Row]) -> list[Row]:
    return [
        {
            "panel": name,
            "method": row["method"],
            "key": row["key"],
            "metric": row["metric"],
            "estimate": row[statistic],
            "ci_low": row[f"{prefix}ci_low"],
            "ci_high": row[f"{prefix}ci_high"],
            "n_seeds": row["n_seeds"],
        }
        for name, statistic, prefix in (("Mean", "mean", ""), ("IQM", "iqm", "iqm_"))
        for row in rows
    ]


def _groups(
    figure: CurveFigure, variants: Sequence[Variant], runs: Mapping[str, Sequence[Path]]
) -> dict[str, list[Path]]:
    """The figure's variants -> their finished runs."""
    keys = figure.variants or tuple(variant.key for variant in variants)
    return {key: list(runs.get(key, ())) for key in keys}


def final_values_by_figure(
    variants: Sequence[Variant], figures: Sequence[CurveFigure], runs: Mapping[str, Sequence[Path]]
) -> dict[str, list[Row]]:
    """Figure stem -> final value of its metric per variant with runs (none: left out)."""
    labels = {variant.key: variant.label for variant in variants}
    return {
        figure.stem: final_rows(
            groups, labels, figure.metric, fraction=figure.final_fraction, per_uav=figure.per_uav
        )
        for figure in figures
        if any((groups := _groups(figure, variants, runs)).values())
    }


def reference_values(
    figures: Sequence[CurveFigure], runs: Mapping[str, Sequence[Path]]
) -> dict[str, dict[str, float]]:
    """Figure stem -> baseline label -> the baseline's value of the figure's ``eval/`` metric on
    the first run's fixed evaluation task set (every run shares it), in the env as trained (no
    safety layer), like the runs' ``eval/*``; figures without baselines or runs left out."""
    first = next((run for run_dirs in runs.values() for run in run_dirs), None)
    if first is None:
        return {}
    reference = load_config(Path(first) / "config.yaml")
    values: dict[str, dict[str, float]] = {}
    for figure in figures:
        for name in figure.baselines:
            policy = baseline_like(name, reference)
            env = policy.make_env(reference.eval_tasks, seed=reference.eval_seed, deployed=False)
            value = evaluate_on_tasks(policy.learner, env, env.sample_tasks())[figure.metric]
            scale = reference.scenario.num_uavs if figure.per_uav else 1
            values.setdefault(figure.stem, {})[label_of(name)] = value / scale
    return values


def write_curves(
    figures: Sequence[CurveFigure], result: LearningResult, out_dir: Path
) -> list[Path]:
    """Write the learning-curve figures (and their final-value intervals) from finished runs.

    Args:
        figures: the figures.
        result: the grid (legend labels and colours), its finished runs (a variant without
            runs is left out of every figure) and the final values.
        out_dir: the study's output folder.

    Returns:
        The files written.
    """
    variants = result.variants
    labels = {variant.key: variant.label for variant in variants}
    colors = palette_for([variant.label for variant in variants])
    written: list[Path] = []
    for figure in figures:
        if figure.stem not in result.finals:
            logger.warning("%s: no finished run; skipped", figure.stem)
            continue
        rows = curve_rows(
            _groups(figure, variants, result.runs),
            labels,
            figure.metric,
            smooth_fraction=figure.smooth,
            per_uav=figure.per_uav,
        )
        written.extend(
            plot_learning_curves(
                rows,
                out_dir / f"{figure.stem}.png",
                ylabel=figure.ylabel,
                title=figure.title,
                log_y=figure.log_y,
                colors=colors,
                references=result.references.get(figure.stem, {}),
            )
        )
        written.extend(
            plot_interval_estimates(
                _final_plot_rows(result.finals[figure.stem]),
                out_dir / f"{figure.stem}_final.png",
                title=f"{figure.title}\nfinal value (mean of the last {figure.final_fraction:.0%}"
                " of each run), over seeds with 95 % bootstrap CIs",
                xlabel=figure.ylabel,
                colors=colors,
            )
        )
    return written


_FINAL_COLUMNS = (
    Column("method", "method"),
    Column("final mean", "mean", 1.0, ".4g"),
    Column("95 % CI", "ci_low", 1.0, ".4g"),
    Column("", "ci_high", 1.0, ".4g"),
    Column("IQM", "iqm", 1.0, ".4g"),
    Column("seeds", "n_seeds", 1.0, ".0f"),
)


def learning_study(
    *,
    name: str,
    description: str,
    variants: tuple[Variant, ...],
    figures: tuple[CurveFigure, ...] = (),
    outputs: Outputs[Any] | None = None,
) -> Study[LearningConfig, LearningResult]:
    """A registered study of ``variants`` trained over seeds, drawn as ``figures`` (plus
    ``outputs``); its table is the final value of each figure's metric per method."""

    def sweeps(config: LearningConfig, context: StudyContext) -> list[Sweep]:
        cells = _cells(variants, config)
        return [Sweep(config.sweep_name, tuple(c for group in cells.values() for c in group))]

    def run(config: LearningConfig, context: StudyContext) -> LearningResult:
        cells = _cells(variants, config)
        (sweep,) = sweeps(config, context)
        report = run_sweep(sweep, context.runs_dir, context.execution, progress=context.progress)
        runs = report.finished_runs(cells)
        return LearningResult(
            variants,
            runs,
            sweep_sources(variants, cells, report),
            report,
            final_values_by_figure(variants, figures, runs),
            None if outputs is None else outputs.compute(variants, runs),
            reference_values(figures, runs),
        )

    def write(result: LearningResult, out_dir: Path) -> list[Path]:
        written = write_curves(figures, result, out_dir)
        if outputs is not None:
            written.extend(outputs.write(result.extra, out_dir))
        written.append(save_table_csv(result.sources, out_dir / "sources.csv"))
        return written

    def table(result: LearningResult) -> str:
        parts = [
            f"{figure.ylabel}, final {figure.final_fraction:.0%} of each run ({figure.metric}):\n"
            + format_table(result.finals[figure.stem], _FINAL_COLUMNS)
            for figure in figures
            if figure.stem in result.finals
        ]
        if outputs is not None:
            parts.append(outputs.table(result.extra))
        return "\n".join(part for part in parts if part)

    return Study(
        name=name,
        description=description,
        presets=LEARNING_PRESETS,
        run=run,
        write=write,
        table=table,
        sweeps=sweeps,
        failures=lambda result: result.report.failure_message,
    )


def scenario_of(runs: Mapping[str, Sequence[Path]]) -> Scenario:
    """The scenario of the first run (all runs of a reproduction share it); the default else."""
    for run_dirs in runs.values():
        for run_dir in run_dirs:
            return load_config(Path(run_dir) / "config.yaml").scenario
    return Scenario()
