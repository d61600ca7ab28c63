"""Figure and axes makers, the legend below the panels, and the PNG + CSV writers.

A figure is saved as PNG with its data as CSV beside it (same stem). Figures are drawn on an
explicit Agg canvas (``matplotlib.figure.Figure`` + ``FigureCanvasAgg``): no pyplot state, no
display needed, nothing happens at import time. Inputs are rows: :data:`Row` maps a column name
(units in the name, e.g. ``rate_bps``) to a number or a label.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FixedFormatter, FixedLocator, NullFormatter

from uavcb.plotting.style import DPI, FIGSIZE_IN, legend_columns
from uavcb.tables import Row

__all__ = [
    "Row",
    "Rows",
    "column",
    "finish_figure",
    "grid_shape",
    "gridded",
    "log_ticks",
    "methods_of",
    "new_axes",
    "new_figure",
    "save_figure",
    "save_table_csv",
]

Rows = Sequence[Row]
"""The rows of a table or figure."""


def column(rows: Rows, name: str) -> list[float]:
    """Column ``name`` of ``rows`` as floats."""
    return [float(row[name]) for row in rows]


def methods_of(rows: Rows, key: str = "method") -> list[str]:
    """The distinct values of column ``key``, as text, in order of first appearance."""
    return list(dict.fromkeys(str(row[key]) for row in rows))


def grid_shape(count: int, max_columns: int) -> tuple[int, int]:
    """``(rows, columns)`` of a panel grid for ``count`` panels, at most ``max_columns`` wide."""
    columns = min(count, max_columns)
    return math.ceil(count / columns), columns


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure of ``width_in`` x ``height_in`` inches on an Agg canvas."""
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def gridded(axes: Axes) -> Axes:
    """``axes`` with its major and (fainter) minor grid lines on."""
    axes.grid(True, which="major", alpha=0.5)
    axes.grid(True, which="minor", alpha=0.15)
    return axes


def log_ticks(axis: Axis, ticks: Sequence[float]) -> None:
    """Label a logarithmic ``axis`` at ``ticks`` only, as plain numbers, minor ticks unlabelled."""
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
    axis.set_minor_formatter(NullFormatter())


def new_axes() -> tuple[Figure, Axes]:
    """A figure of :data:`~uavcb.plotting.style.FIGSIZE_IN` with one gridded axes."""
    figure = new_figure(*FIGSIZE_IN)
    return figure, gridded(figure.add_subplot())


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
