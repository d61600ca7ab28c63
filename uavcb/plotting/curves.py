"""Curves with confidence bands: a line per method over x, its interval shaded; learning curves
(a metric of several methods versus epoch, mean over seeds with its band)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter, MaxNLocator

from uavcb.plotting.figures import Row, Rows, column, methods_of, new_axes, save_figure
from uavcb.plotting.style import (
    FIGSIZE_IN,
    FORMATION_GREYS,
    LINESTYLES,
    PALETTE,
    colors_for,
    legend_columns,
)

__all__ = ["band_line", "plot_learning_curves"]


def band_line(
    axes: Axes,
    x: Sequence[float],
    rows: Rows,
    color: str,
    index: int,
    label: str,
    *,
    alpha: float = 0.2,
    marker: str | None = None,
    linewidth: float = 1.7,
) -> None:
    """Draw ``rows``' ``mean`` over ``x`` as a line and ``ci_low``..``ci_high`` as a band;
    ``index`` (the method's place) picks the line style once the palette's colours repeat."""
    axes.fill_between(
        x, column(rows, "ci_low"), column(rows, "ci_high"), color=color, alpha=alpha, linewidth=0
    )
    axes.plot(
        x,
        column(rows, "mean"),
        color=color,
        linestyle=LINESTYLES[index // len(PALETTE) % len(LINESTYLES)],
        marker=marker,
        markersize=3.2,
        linewidth=linewidth,
        label=label,
    )


def plot_learning_curves(
    rows: Rows,
    png_path: str | Path,
    *,
    ylabel: str,
    title: str | None = None,
    xlabel: str = "Epoch",
    log_y: bool = False,
    colors: Mapping[str, str] | None = None,
    references: Mapping[str, float] | None = None,
) -> tuple[Path, Path]:
    """Learning curves of several methods on one axes: mean over seeds, shaded 95 % band.

    Args:
        rows: columns ``method``, ``epoch``, ``mean``, ``ci_low``, ``ci_high``, ``n_seeds``
            (one row per method and epoch, as :func:`uavcb.experiments.stats.curve_rows`).
        png_path: where to save the PNG; the CSV goes beside it.
        ylabel: y-axis label with its unit.
        title: axes title.
        xlabel: x-axis label.
        log_y: logarithmic y axis (ignored when a value is not positive).
        colors: method -> colour (the same method, the same colour in every figure); others
            take :data:`PALETTE` in order.
        references: label -> value of a fixed policy, drawn as a dashed horizontal line and
            written to the CSV as rows of ``kind`` ``reference`` at the first and last epoch.

    Returns:
        ``(png_path, csv_path)``.
    """
    figure, axes = new_axes()
    methods = methods_of(rows)
    palette = colors_for(methods, colors)
    positive = all(float(row["ci_low"]) > 0 for row in rows)
    for index, method in enumerate(methods):
        mine = [row for row in rows if row["method"] == method]
        epochs = column(mine, "epoch")
        seeds = int(mine[0]["n_seeds"])
        band_line(axes, epochs, mine, palette[method], index, f"{method} (n = {seeds})", alpha=0.18)
    span = (min(column(rows, "epoch")), max(column(rows, "epoch"))) if rows else (0, 0)
    reference_rows: list[Row] = []
    for label, value in (references or {}).items():
        color = FORMATION_GREYS.get(label, "0.4")
        axes.axhline(value, color=color, linestyle="--", linewidth=1.3, label=f"{label} (fixed)")
        reference_rows += [
            {"method": label, "kind": "reference", "epoch": epoch, "mean": value} for epoch in span
        ]
    if log_y and positive and rows:
        axes.set_yscale("log")
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        axes.yaxis.set_major_formatter(plain)
        axes.yaxis.set_minor_formatter(plain)
        axes.tick_params(axis="y", which="minor", labelsize=7.5)
    if rows:
        epochs = column(rows, "epoch")
        axes.set_xlim(min(epochs), max(epochs))
        axes.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 2.5, 5, 10]))
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    if title:
        axes.set_title(title, fontsize=10)
    if methods:
        labels = [f"{method} (n = 0)" for method in methods]
        figure.legend(
            loc="outside lower center",
            ncols=legend_columns(labels, FIGSIZE_IN[0]),
            fontsize=8.5,
            title="mean over seeds, shaded: 95 % bootstrap CI",
            title_fontsize=8,
            frameon=False,
        )
    return save_figure(figure, [*rows, *reference_rows], png_path)
