"""Point estimates with their confidence intervals: one panel per quantity, one row per method."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

from uavcb.plotting.figures import Row, Rows, column, methods_of, new_figure, save_figure
from uavcb.plotting.style import PALETTE, colors_for

__all__ = ["plot_interval_estimates"]


def plot_interval_estimates(
    rows: Rows,
    png_path: str | Path,
    *,
    bar: Literal["interval", "estimate"] = "interval",
    origins: Mapping[str, float] | None = None,
    log_panels: Sequence[str] = (),
    title: str | None = None,
    xlabel: str | None = None,
    reference_label: str = "paper",
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Point estimates with their confidence intervals, one panel per quantity (rliable style).

    Each method is a row of every panel, drawn one of two ways:

    * ``bar="interval"``: a bar spans the interval and a tick marks the estimate;
    * ``bar="estimate"``: a bar runs from the panel's origin to the estimate and whiskers span
      the interval; with the origin at a reference (e.g. 100 % of an optimiser) a bar's length
      is the gap to it. The origin is drawn as a dashed line.

    An optional reference value (e.g. the paper's) is marked with a cross. Methods past the
    palette's length are hatched.

    Args:
        rows: columns ``panel`` (panel title: the quantity or statistic), ``method``,
            ``estimate``, ``ci_low``, ``ci_high`` and optionally ``reference`` (NaN or absent =
            none); the first row of each panel and method is drawn.
        png_path: where to save the PNG; the CSV goes beside it.
        bar: what the bars show (above).
        origins: panel -> where its bars start with ``bar="estimate"`` (default 0).
        log_panels: panels with a logarithmic x axis where every ``ci_low`` is > 0 (their bars
            start at a third of the lowest ``ci_low``).
        title: figure title.
        xlabel: x-axis label of every panel (the quantity with its unit).
        reference_label: legend label of the reference marks.
        colors: method -> colour; others take :data:`~uavcb.plotting.style.PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = methods_of(rows, "panel")
    methods = methods_of(rows)
    palette = colors_for(methods, colors)
    figure = new_figure(3.0 * max(len(panels), 1) + 1.2, 0.42 * len(methods) + 1.5)
    grid = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    marked = False
    for axes, panel in zip(grid, panels, strict=False):
        own: dict[str, Row] = {}
        for row in rows:
            if row["panel"] == panel:
                own.setdefault(str(row["method"]), row)
        lows = column(list(own.values()), "ci_low")
        log_x = panel in log_panels and min(lows) > 0
        if log_x:
            axes.set_xscale("log")
            origin = min(lows) / 3.0
        else:
            origin = (origins or {}).get(panel, 0.0)
            axes.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useMathText=True)
            if bar == "estimate":
                axes.axvline(origin, color="0.35", linestyle="--", linewidth=1.0)
        for position, method in enumerate(methods):
            if method not in own:
                continue
            row = own[method]
            low, high = float(row["ci_low"]), float(row["ci_high"])
            estimate = float(row["estimate"])
            if bar == "interval":
                left, width = low, max(high - low, 0.0)
            else:
                left, width = origin, estimate - origin
            axes.barh(
                position,
                width,
                left=left,
                height=0.62,
                color=palette[method],
                alpha=0.55 if bar == "interval" else 0.8,
                hatch="//" if position >= len(PALETTE) else None,  # the palette came round
            )
            if bar == "interval":
                axes.plot(
                    [estimate, estimate],
                    [position - 0.31, position + 0.31],
                    color=palette[method],
                    linewidth=2.2,
                )
            elif high > low:
                axes.errorbar(
                    estimate,
                    position,
                    xerr=[[estimate - low], [high - estimate]],
                    fmt="none",
                    ecolor="black",
                    elinewidth=1.1,
                    capsize=3,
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
        axes.tick_params(axis="x", labelsize=8)
        axes.margins(x=0.1)
    grid[0].set_yticks(range(len(methods)), methods)
    grid[0].invert_yaxis()
    if title:
        figure.suptitle(title, fontsize=10)
    if marked:
        figure.legend(loc="outside lower center", fontsize=8.5, ncols=2, frameon=False)
    return save_figure(figure, rows, png_path)
