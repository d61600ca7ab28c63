"""Learning studies: a grid of training runs over seeds and their learning-curve figures.

:class:`LearningStudy` is a :class:`~uavcb.experiments.study.Study` declared from data: the
variants (from the study's module) and its learning-curve figures (:class:`CurveFigure`). Its
config is a :class:`~uavcb.experiments.grid.GridConfig` (a budget of
:data:`~uavcb.experiments.grid.BUDGETS` and the number of seeds); the cells go into the sweep
``<runs_dir>/reproduce-<budget>/`` shared by every learning study, so a run needed twice is
trained once and an interrupted reproduction resumes. A study that needs more than curves
(a mission table, formations) subclasses it and extends :meth:`LearningStudy.compute`,
:meth:`~LearningStudy.write` and :meth:`~LearningStudy.table`; any other study draws curves of
its own grid with :func:`learning_result` and :func:`write_curves`.

Figures are ``<out>/<stem>.png`` with ``<stem>.csv`` beside it. Curves are the mean over seeds
with a 95 % percentile-bootstrap band; ``<stem>_final.*`` gives the final value's mean and IQM
with their intervals.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from uavcb.experiments.grid import BUDGETS, Grid, GridConfig, Variant
from uavcb.experiments.stats import curve_rows, final_rows
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.plotting import palette_for, plot_interval_estimates
from uavcb.plotting.curves import plot_learning_curves
from uavcb.registry import label_of
from uavcb.runs import baseline_like, evaluate_on_tasks, load_config
from uavcb.tables import Column, Row, format_table

__all__ = [
    "LEARNING_PRESETS",
    "CurveFigure",
    "LearningResult",
    "LearningStudy",
    "baseline_levels",
    "learning_result",
    "learning_table",
    "write_curves",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class CurveFigure:
    """A learning-curve figure: one metric of ``metrics.csv`` versus epoch, one curve per
    variant, mean over seeds with a 95 % bootstrap band; plus the final value per variant."""

    stem: str
    """File stem of the PNG and CSVs (``<stem>.png``, ``<stem>.csv``, ``<stem>_final.*``)."""
    metric: str
    """Column of ``metrics.csv`` (``eval/reward``, ``losses/value_loss``, ...)."""
    ylabel: str
    """y-axis label with its unit."""
    title: str
    """Axes title (names the paper's figure)."""
    variants: tuple[str, ...] = ()
    """Variant keys drawn, in order; empty = every variant of the experiment."""
    smooth: float = 0.0
    """Trailing moving-average window as a fraction of the points of a curve (0 = none)."""
    per_uav: bool = False
    """Divide by the number of UAVs N of each run (energy per UAV, as the paper's Fig. 6)."""
    log_y: bool = False
    """Logarithmic y axis (losses)."""
    final_fraction: float = 0.1
    """The final value of a run is its mean over this last fraction of the curve's points."""
    baselines: tuple[str, ...] = ()
    """Fixed policies (registry names, e.g. ``stay``) drawn as horizontal lines: their value of
    ``metric`` (an ``eval/`` metric) on the runs' fixed evaluation task set."""

    def __post_init__(self) -> None:
        if self.baselines and not self.metric.startswith("eval/"):
            raise ValueError(f"baselines need an eval/ metric, got metric {self.metric!r}")
        if not 0.0 <= self.smooth < 1.0:
            raise ValueError(f"smooth must be in [0, 1), got {self.smooth!r}")
        if not 0.0 < self.final_fraction <= 1.0:
            raise ValueError(f"final_fraction must be in (0, 1], got {self.final_fraction!r}")


LEARNING_PRESETS: dict[str, GridConfig] = {
    name: GridConfig(budget=name, seeds=BUDGETS[name].seeds) for name in ("tiny", "quick", "paper")
}
"""The presets of every learning study: each budget with its default number of seeds."""


@dataclass(frozen=True)
class LearningResult:
    """The finished runs of a grid, with the final values and baseline levels of its figures."""

    variants: tuple[Variant, ...]
    """The grid's variants (legend order and colours)."""
    runs: dict[str, list[Path]]
    """Variant key -> finished run directories (seed order)."""
    finals: dict[str, list[Row]]
    """Figure stem -> final value per method (:func:`~uavcb.experiments.stats.final_rows`)."""
    levels: dict[str, dict[str, float]]
    """Figure stem -> baseline label -> its value of the figure's metric
    (:func:`baseline_levels`)."""


def learning_result(figures: Sequence[CurveFigure], runs: TrainedRuns) -> LearningResult:
    """The final values and baseline levels of ``figures`` over the finished runs."""
    variants, finished = runs.grid.variants, runs.finished
    return LearningResult(
        variants,
        finished,
        final_values_by_figure(variants, figures, finished),
        baseline_levels(figures, finished),
    )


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


def baseline_levels(
    figures: Sequence[CurveFigure], runs: Mapping[str, Sequence[Path]]
) -> dict[str, dict[str, float]]:
    """Figure stem -> baseline label -> the baseline's value of the figure's ``eval/`` metric on
    the first run's fixed evaluation task set (every run shares it), in the env as trained (no
    safety layer), like the runs' ``eval/*``; figures without baselines or runs left out."""
    first = next((run for run_dirs in runs.values() for run in run_dirs), None)
    if first is None:
        return {}
    config = load_config(Path(first) / "config.yaml")
    values: dict[str, dict[str, float]] = {}
    for figure in figures:
        for name in figure.baselines:
            policy = baseline_like(name, config)
            env = policy.make_env(config.eval_tasks, seed=config.eval_seed, deployed=False)
            value = evaluate_on_tasks(policy.learner, env, env.sample_tasks())[figure.metric]
            scale = config.scenario.num_uavs if figure.per_uav else 1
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
                references=result.levels.get(figure.stem, {}),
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


def learning_table(figures: Sequence[CurveFigure], result: LearningResult) -> str:
    """The final value of each figure's metric per method (printed summary)."""
    return "\n".join(
        f"{figure.ylabel}, final {figure.final_fraction:.0%} of each run ({figure.metric}):\n"
        + format_table(result.finals[figure.stem], _FINAL_COLUMNS)
        for figure in figures
        if figure.stem in result.finals
    )


class LearningStudy(Study[GridConfig, LearningResult]):
    """A study of ``variants`` trained over seeds and drawn as ``figures``; its table is the
    final value of each figure's metric per method."""

    def __init__(
        self,
        *,
        name: str,
        description: str,
        variants: tuple[Variant, ...],
        figures: tuple[CurveFigure, ...] = (),
    ) -> None:
        super().__init__(name=name, description=description, presets=LEARNING_PRESETS)
        self.variants = variants
        """The grid's variants."""
        self.figures = figures
        """The learning-curve figures."""

    def grid(self, config: GridConfig) -> Grid:
        return Grid.of(self.variants, config)

    def compute(
        self, config: GridConfig, runs: TrainedRuns, context: StudyContext
    ) -> LearningResult:
        return learning_result(self.figures, runs)

    def write(self, result: LearningResult, out_dir: Path) -> list[Path]:
        return write_curves(self.figures, result, out_dir)

    def table(self, result: LearningResult) -> str:
        return learning_table(self.figures, result)
