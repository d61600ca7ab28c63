"""What the figures of every study share: the palette, figure and axes makers, the legend
below the panels, interval bands, the interval-estimate figure and the PNG + CSV writers.

Each study draws its own figures (:mod:`uavcb.studies`); a figure is saved as PNG with its data
as CSV beside it (same stem). Figures are drawn on an explicit Agg canvas
(``matplotlib.figure.Figure`` + ``FigureCanvasAgg``): no pyplot state, no display needed,
nothing happens at import time. Inputs are rows: :data:`Row` maps a column name (units in the
name, e.g. ``rate_bps``) to a number or a label.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    "DPI",
    "FIGSIZE_IN",
    "FORMATION_GREYS",
    "LINESTYLES",
    "PALETTE",
    "ROUND_TICKS",
    "Row",
    "Rows",
    "band_line",
    "colors_for",
    "column",
    "finish_figure",
    "grid_shape",
    "gridded",
    "legend_columns",
    "methods_of",
    "new_axes",
    "new_figure",
    "palette_for",
    "plot_interval_estimates",
    "save_figure",
    "save_table_csv",
]

DPI = 150
"""Resolution of saved PNGs [dots per inch]."""

FIGSIZE_IN = (6.4, 4.6)

Row = Mapping[str, float | int | str]
"""One row of a table or figure: column name (with its unit) -> number or label."""
Rows = Sequence[Row]
"""The rows of a table or figure."""

ROUND_TICKS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)


def save_table_csv(rows: Rows, path: str | Path) -> Path:
    """Write ``rows`` as a CSV table with a header line; columns in first-seen order.

    Floats are written with full precision (``repr``). Parent folders are created.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = list(dict.fromkeys(name for row in rows for name in row))
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return path


def new_axes() -> tuple[Figure, Axes]:
    figure = Figure(figsize=FIGSIZE_IN, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.grid(True, which="major", alpha=0.5)
    axes.grid(True, which="minor", alpha=0.15)
    return figure, axes


def save_figure(figure: Figure, rows: Rows, png_path: str | Path) -> tuple[Path, Path]:
    """Save the PNG at ``png_path`` and the rows as CSV with the same stem."""
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png_path, dpi=DPI)
    return png_path, save_table_csv(rows, png_path.with_suffix(".csv"))


def finish_figure(
    figure: Figure,
    rows: Rows,
    png_path: str | Path,
    legend: Mapping[str, Artist],
    width_in: float,
    title: str | None,
    legend_title: str | None = None,
    *,
    most: int = 5,
    title_size: float = 10,
) -> tuple[Path, Path]:
    """One legend below the panels (label -> handle; none when empty), the figure title, then
    :func:`save_figure`."""
    if legend:
        labels = list(legend)
        figure.legend(
            list(legend.values()),
            labels,
            loc="outside lower center",
            ncols=legend_columns(labels, width_in, most=most),
            fontsize=8.5,
            title=legend_title,
            title_fontsize=8,
            frameon=False,
        )
    if title:
        figure.suptitle(title, fontsize=title_size)
    return save_figure(figure, rows, png_path)


def column(rows: Rows, name: str) -> list[float]:
    return [float(row[name]) for row in rows]


# ----------------------------------------------------------------------------- learning results
PALETTE = (
    "#0072B2",
    "#E69F00",
    "#009E73",
    "#CC79A7",
    "#D55E00",
    "#56B4E9",
    "#000000",
    "#F0E442",
)
"""Okabe-Ito colour-blind-safe colours, in the order methods first appear in the rows."""

LINESTYLES = ("-", "--", "-.", ":")
"""Line styles, cycled once the palette's colours repeat."""

FORMATION_GREYS: dict[str, str] = {"LAA": "0.25", "RAA": "0.55", "stay": "0.75"}
"""The fixed baselines are drawn in these greys in every figure (by label)."""


def methods_of(rows: Rows, key: str = "method") -> list[str]:
    return list(dict.fromkeys(str(row[key]) for row in rows))


def colors_for(methods: Sequence[str], given: Mapping[str, str] | None = None) -> dict[str, str]:
    """``given`` colours where named, else :data:`PALETTE` in order of first appearance."""
    return {
        method: (given or {}).get(method, PALETTE[index % len(PALETTE)])
        for index, method in enumerate(methods)
    }


def palette_for(methods: Sequence[str]) -> dict[str, str]:
    """:data:`PALETTE` colours by place in ``methods``: pass the result as ``colors=`` so that a
    method keeps its colour in every figure, whatever subset a figure draws."""
    return colors_for(methods)


def legend_columns(labels: Sequence[str], width_in: float, most: int = 3) -> int:
    """Legend columns (at most ``most``) whose labels fit ``width_in`` at 8.5 pt."""
    longest = max((len(label) for label in labels), default=1)
    per_column_in = 0.068 * longest + 0.55  # ~0.068 in per character plus the line sample
    return max(1, min(most, len(labels), int(width_in // per_column_in)))


def grid_shape(count: int, max_columns: int) -> tuple[int, int]:
    columns = min(count, max_columns)
    return math.ceil(count / columns), columns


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


def plot_interval_estimates(
    rows: Rows,
    png_path: str | Path,
    *,
    title: str | None = None,
    xlabel: str | None = None,
    reference_label: str = "paper",
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Point estimates with their confidence intervals, one panel per quantity (rliable style).

    Each method is a row of every panel: a bar spanning the interval and a tick at the
    estimate; an optional reference value (e.g. the paper's) is marked with a cross.

    Args:
        rows: columns ``panel`` (panel title: the quantity or statistic), ``method``,
            ``estimate``, ``ci_low``, ``ci_high`` and optionally ``reference`` (NaN or absent =
            none).
        png_path: where to save the PNG; the CSV goes beside it.
        title: figure title.
        xlabel: x-axis label of every panel (the quantity with its unit).
        reference_label: legend label of the reference marks.
        colors: method -> colour; others take :data:`PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = methods_of(rows, "panel")
    methods = methods_of(rows)
    palette = colors_for(methods, colors)
    figure = Figure(
        figsize=(3.0 * max(len(panels), 1) + 1.2, 0.42 * len(methods) + 1.5),
        layout="constrained",
    )
    FigureCanvasAgg(figure)
    grid = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    marked = False
    for axes, panel in zip(grid, panels, strict=False):
        for position, method in enumerate(methods):
            found = [r for r in rows if r["panel"] == panel and r["method"] == method]
            if not found:
                continue
            row = found[0]
            low, high = float(row["ci_low"]), float(row["ci_high"])
            estimate = float(row["estimate"])
            width = high - low
            axes.barh(
                position,
                width if width > 0 else 0.0,
                left=low,
                height=0.62,
                color=palette[method],
                alpha=0.55,
            )
            axes.plot(
                [estimate, estimate],
                [position - 0.31, position + 0.31],
                color=palette[method],
                linewidth=2.2,
            )
            reference = float(row.get("reference", math.nan))
            if math.isfinite(reference):
                axes.plot(
                    reference,
                    position,
                    marker="x",
                    color="black",
                    markersize=6,
                    linestyle="none",
                    label=None if marked else reference_label,
                )
                marked = True
        axes.set_title(panel, fontsize=9)
        if xlabel:
            axes.set_xlabel(xlabel, fontsize=9)
        axes.grid(True, axis="x", alpha=0.4)
        axes.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useMathText=True)
        axes.tick_params(axis="x", labelsize=8)
        axes.margins(x=0.12)
    grid[0].set_yticks(range(len(methods)), methods)
    grid[0].invert_yaxis()
    if title:
        figure.suptitle(title, fontsize=10)
    if marked:
        figure.legend(loc="outside lower center", fontsize=8.5, ncols=2, frameon=False)
    return save_figure(figure, rows, png_path)


# ----------------------------------------------------------------------------- physical studies


def new_figure(width_in: float, height_in: float) -> Figure:
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def gridded(axes: Axes) -> Axes:
    axes.grid(True, which="major", alpha=0.5)
    axes.grid(True, which="minor", alpha=0.15)
    return axes


# ----------------------------------------------------------------------------- generalisation


# ----------------------------------------------------------------------------- scaling


# ----------------------------------------------------------------------------- optimality gap
