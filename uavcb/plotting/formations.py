"""Formation views several studies draw: top views of formations (with their starts, the flight
box and the BS direction) and the 3-D flight paths of a mission."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.ticker import MaxNLocator

from uavcb.plotting.figures import (
    Row,
    Rows,
    column,
    grid_shape,
    methods_of,
    new_figure,
    save_figure,
)
from uavcb.plotting.style import PALETTE

__all__ = ["plot_flight_paths_3d", "plot_formations_top_view"]


def plot_formations_top_view(
    rows: Rows,
    png_path: str | Path,
    *,
    panel: str = "method",
    bs_azimuth_rad: Mapping[str, float] | None = None,
    box_half_m: float | None = None,
    centred: bool = False,
    titles: Mapping[str, str] | None = None,
    title: str | None = None,
    max_columns: int = 4,
) -> tuple[Path, Path]:
    """Top views of formations, one panel per value of column ``panel`` (e.g. paper Fig. 8).

    Each UAV of a formation is a dot at its (x, y), coloured by its height (one colour scale for
    every panel) and sized by its excitation weight; rows of stage ``start`` are the start
    positions, hollow grey circles joined to their UAV's slot; an arrow in the top-left corner
    points toward the BS (equal aspect: directions are true).

    Args:
        rows: columns ``<panel>``, ``uav``, ``x_m``, ``y_m``, ``z_m``, ``weight`` [0, 1] and
            optionally ``stage`` (``start`` or ``formation``; absent = ``formation``).
        png_path: where to save the PNG; the CSV goes beside it.
        panel: the column whose values are the panels.
        bs_azimuth_rad: panel -> azimuth of the BS seen from the formation [rad] (no arrow
            where absent).
        box_half_m: half side L / 2 of the flight box [m]: the box is outlined and every panel
            shows it; default each panel fits its own formation.
        centred: the positions are relative to each formation's centroid; heights are then
            coloured on a diverging scale centred on 0.
        titles: panel -> panel title (default the panel's value).
        title: figure title.
        max_columns: panels per row.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = methods_of(rows, panel)
    nrows, ncols = grid_shape(max(len(panels), 1), max_columns)
    figure = new_figure(3.7 * ncols + 0.9, 3.6 * nrows + 0.5)
    grid = figure.subplots(nrows, ncols, squeeze=False).ravel()
    formation = [row for row in rows if row.get("stage", "formation") == "formation"]
    heights = column(formation, "z_m") or [0.0, 1.0]
    if centred:
        high = max(max(abs(h) for h in heights), 1e-3)
        colours = {"cmap": "coolwarm", "vmin": -high, "vmax": high}
    else:
        low, high = min(heights), max(heights)
        if high - low < 1e-6:
            low, high = low - 1.0, high + 1.0
        colours = {"cmap": "viridis", "vmin": low, "vmax": high}
    mappable = None
    for index, (axes, name) in enumerate(zip(grid, panels, strict=False)):
        mine = [row for row in rows if str(row[panel]) == name]
        slots = {row["uav"]: row for row in mine if row.get("stage", "formation") == "formation"}
        starts = [row for row in mine if row.get("stage") == "start"]
        _starts(axes, starts, slots)
        formed = list(slots.values())
        mappable = axes.scatter(
            column(formed, "x_m"),
            column(formed, "y_m"),
            c=column(formed, "z_m"),
            s=[12 + 40 * w for w in column(formed, "weight")],
            edgecolors="black",
            linewidths=0.5,
            label="formation",
            zorder=3,
            **colours,
        )
        if box_half_m is not None:
            half = box_half_m
            axes.plot(
                [-half, half, half, -half, -half],
                [-half, -half, half, half, -half],
                color="0.3",
                linewidth=0.8,
                linestyle="--",
            )
            reach = 1.08 * half
        else:
            reach = 1.15 * max(max(abs(v) for row in mine for v in _xy(row)), 0.5)
        if bs_azimuth_rad is not None and name in bs_azimuth_rad:
            _bs_compass(axes, bs_azimuth_rad[name])
        axes.set_xlim(-reach, reach)
        axes.set_ylim(-reach, reach)
        axes.set_aspect("equal")
        axes.grid(True, alpha=0.3)
        axes.tick_params(labelsize=8)
        axes.set_xlabel("x (m)", fontsize=8.5)
        if index % ncols == 0:
            axes.set_ylabel("y (m)", fontsize=8.5)
        axes.set_title((titles or {}).get(name, name), fontsize=8.5)
    for axes in grid[len(panels) :]:
        axes.set_visible(False)
    if mappable is not None:
        label = "height - centroid (m)" if centred else "altitude z (m)"
        figure.colorbar(mappable, ax=list(grid), label=label, shrink=0.85)
        if any(row.get("stage") == "start" for row in rows):
            grid[0].legend(loc="lower left", fontsize=7.5, markerscale=0.8)
    if title:
        figure.suptitle(title, fontsize=10)
    return save_figure(figure, rows, png_path)


def _xy(row: Row) -> tuple[float, float]:
    return float(row["x_m"]), float(row["y_m"])


def _starts(axes: Axes, starts: Rows, slots: Mapping[float | int | str, Row]) -> None:
    """Start positions as hollow grey circles, each joined to its UAV's slot."""
    if not starts:
        return
    for start in starts:
        if start["uav"] in slots:
            (x0, y0), (x1, y1) = _xy(start), _xy(slots[start["uav"]])
            axes.plot([x0, x1], [y0, y1], color="0.75", linewidth=0.6, zorder=1)
    axes.scatter(
        column(starts, "x_m"),
        column(starts, "y_m"),
        s=18,
        facecolors="none",
        edgecolors="0.55",
        linewidths=0.8,
        label="start",
        zorder=2,
    )


def _bs_compass(axes: Axes, azimuth_rad: float) -> None:
    """An arrow toward the BS in the top-left corner of ``axes`` (axes fraction)."""
    ux, uy = math.cos(azimuth_rad), math.sin(azimuth_rad)
    centre = (0.13, 0.87)
    axes.annotate(
        "",
        xy=(centre[0] + 0.08 * ux, centre[1] + 0.08 * uy),
        xytext=(centre[0] - 0.08 * ux, centre[1] - 0.08 * uy),
        xycoords="axes fraction",
        arrowprops={"arrowstyle": "-|>", "color": PALETTE[4], "linewidth": 1.6},
        zorder=5,
    )
    axes.text(
        centre[0],
        centre[1] - 0.13,
        "to BS",
        transform=axes.transAxes,
        color=PALETTE[4],
        fontsize=8,
        ha="center",
        va="top",
    )


def plot_flight_paths_3d(
    rows: Rows,
    png_path: str | Path,
    *,
    stages: Sequence[str],
    bs_xy_m: Sequence[tuple[float, float]] = (),
    z_range_m: tuple[float, float] | None = None,
    title: str | None = None,
    max_columns: int = 4,
) -> tuple[Path, Path]:
    """Flight paths of the swarm, one 3-D panel per method.

    Each UAV flies between consecutive stages by the paper's flight rule (Eq. 9): horizontally
    at its altitude, then vertically; the path is drawn so. Stage positions are marked (the
    first hollow). Arrows on the floor of the box point toward each BS.

    Args:
        rows: columns ``method``, ``uav``, ``stage``, ``x_m``, ``y_m``, ``z_m``.
        png_path: where to save the PNG; the CSV goes beside it.
        stages: stage names in flight order (legend text as given).
        bs_xy_m: horizontal BS positions [m], one per leg after the first stage.
        z_range_m: altitude range of every panel [m] (e.g. H_min, H_max); default the data's.
        title: figure title.
        max_columns: panels per row.

    Returns:
        ``(png_path, csv_path)``.
    """
    methods = methods_of(rows)
    nrows, ncols = grid_shape(max(len(methods), 1), max_columns)
    figure = new_figure(3.6 * ncols, 3.4 * nrows + 0.6)
    markers = ("o", "s", "^", "D", "v")
    stage_colors = ("0.45", PALETTE[0], PALETTE[4], PALETTE[2], PALETTE[1])
    xs, ys = column(rows, "x_m"), column(rows, "y_m")
    reach = max((abs(v) for v in (*xs, *ys)), default=1.0) * 1.05
    for index, method in enumerate(methods):
        axes = figure.add_subplot(nrows, ncols, index + 1, projection="3d")
        mine = [row for row in rows if row["method"] == method]
        by_uav: dict[object, dict[str, tuple[float, float, float]]] = {}
        for row in mine:
            by_uav.setdefault(row["uav"], {})[str(row["stage"])] = (
                float(row["x_m"]),
                float(row["y_m"]),
                float(row["z_m"]),
            )
        for points in by_uav.values():
            for here, there in zip(stages, stages[1:], strict=False):
                if here in points and there in points:
                    (x0, y0, z0), (x1, y1, z1) = points[here], points[there]
                    axes.plot([x0, x1, x1], [y0, y1, y1], [z0, z0, z1], color="0.6", linewidth=0.7)
        low_z = min(column(rows, "z_m")) if z_range_m is None else z_range_m[0]
        for position, stage in enumerate(stages):
            at = [row for row in mine if row["stage"] == stage]
            axes.scatter(
                column(at, "x_m"),
                column(at, "y_m"),
                column(at, "z_m"),
                marker=markers[position % len(markers)],
                s=20,
                facecolors="none" if position == 0 else stage_colors[position % 5],
                edgecolors=stage_colors[position % len(stage_colors)],
                linewidths=0.9,
                depthshade=False,
                label=stage if index == 0 else None,
            )
        for leg, (bx, by) in enumerate(bs_xy_m):
            norm = math.hypot(bx, by) or 1.0
            axes.quiver(
                0.55 * reach * bx / norm,
                0.55 * reach * by / norm,
                low_z,
                0.4 * reach * bx / norm,
                0.4 * reach * by / norm,
                0.0,
                color=stage_colors[(leg + 1) % len(stage_colors)],
                linewidth=1.2,
                arrow_length_ratio=0.15,
            )
        axes.set_xlim(-reach, reach)
        axes.set_ylim(-reach, reach)
        if z_range_m is not None:
            axes.set_zlim(*z_range_m)
        axes.set_box_aspect((1.0, 1.0, 0.55))
        axes.set_title(method, fontsize=9.5)
        axes.set_xlabel("x (m)", fontsize=8, labelpad=-2)
        axes.set_ylabel("y (m)", fontsize=8, labelpad=-2)
        axes.set_zlabel("z (m)", fontsize=8, labelpad=-2)
        axes.zaxis.set_major_locator(MaxNLocator(nbins=4))
        axes.tick_params(labelsize=6.5, pad=-1)
        axes.view_init(elev=24, azim=-60)
    if title:
        figure.suptitle(title, fontsize=10.5)
    if methods:
        figure.legend(
            loc="outside lower center", ncols=len(stages) + 1, fontsize=8.5, frameon=False
        )
    return save_figure(figure, rows, png_path)
