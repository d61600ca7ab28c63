"""The figures studies share, and what every figure shares.

* :mod:`~uavcb.plotting.style`: resolution, palette, line styles, tick values, legend columns;
* :mod:`~uavcb.plotting.figures`: rows, figure and axes makers, the legend below the panels,
  the PNG + CSV writers;
* :mod:`~uavcb.plotting.curves`: lines with interval bands, learning curves;
* :mod:`~uavcb.plotting.intervals`: point estimates with their intervals (the bar figure);
* :mod:`~uavcb.plotting.formations`: top views of formations, 3-D flight paths;
* :mod:`~uavcb.plotting.patterns`, :mod:`~uavcb.plotting.physics`: the beam-pattern figure and
  the rate / power curves of the physics.

Each study draws its own figures (:mod:`uavcb.studies`) from these; a figure is saved as PNG with
its data as CSV beside it (same stem). The shared helpers are importable from this package.
"""

from uavcb.plotting.curves import band_line
from uavcb.plotting.figures import (
    Row,
    Rows,
    column,
    finish_figure,
    grid_shape,
    gridded,
    log_ticks,
    methods_of,
    new_axes,
    new_figure,
    save_figure,
    save_table_csv,
)
from uavcb.plotting.intervals import plot_interval_estimates
from uavcb.plotting.style import (
    DPI,
    FIGSIZE_IN,
    FORMATION_GREYS,
    LINESTYLES,
    PALETTE,
    ROUND_TICKS,
    colors_for,
    legend_columns,
    palette_for,
)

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
    "log_ticks",
    "methods_of",
    "new_axes",
    "new_figure",
    "palette_for",
    "plot_interval_estimates",
    "save_figure",
    "save_table_csv",
]
