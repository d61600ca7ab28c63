"""Matplotlib figures of uavcb, each saved as PNG with its data as CSV beside it (same stem).

Figures are drawn on an explicit Agg canvas (``matplotlib.figure.Figure`` +
``FigureCanvasAgg``): no pyplot state, no display needed, nothing happens at import time.
The functions take plain rows (``dict`` of column -> value, units in the column names) so that
this module depends on no experiment; the experiments produce the rows.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import (
    FixedFormatter,
    FixedLocator,
    FuncFormatter,
    MaxNLocator,
    NullFormatter,
)

__all__ = [
    "DPI",
    "PALETTE",
    "palette_for",
    "plot_bar_intervals",
    "plot_beam_pattern",
    "plot_flight_paths_3d",
    "plot_formations_top_view",
    "plot_interval_estimates",
    "plot_learning_curves",
    "plot_pareto_fronts",
    "plot_phase_error",
    "plot_power_speed",
    "plot_rate_distance",
    "plot_sync_energy",
    "plot_versus_distance",
    "plot_versus_swarm_size",
    "save_table_csv",
    "save_table_markdown",
]

DPI = 150
"""Resolution of saved PNGs [dots per inch]."""

_FIGSIZE_IN = (6.4, 4.6)

Rows = Sequence[Mapping[str, object]]

_ROUND_TICKS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)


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


def _new_axes() -> tuple[Figure, Axes]:
    figure = Figure(figsize=_FIGSIZE_IN, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.grid(True, which="major", alpha=0.5)
    axes.grid(True, which="minor", alpha=0.15)
    return figure, axes


def _save(figure: Figure, rows: Rows, png_path: str | Path) -> tuple[Path, Path]:
    """Save the PNG at ``png_path`` and the rows as CSV with the same stem."""
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(png_path, dpi=DPI)
    return png_path, save_table_csv(rows, png_path.with_suffix(".csv"))


def _finish_figure(
    figure: Figure,
    rows: Rows,
    png_path: str | Path,
    legend: Mapping[str, object],
    width_in: float,
    title: str | None,
    legend_title: str | None = None,
    *,
    most: int = 5,
    title_size: float = 10,
) -> tuple[Path, Path]:
    """One legend below the panels (label -> handle; none when empty), the figure title, then
    :func:`_save`."""
    if legend:
        labels = list(legend)
        figure.legend(
            list(legend.values()),
            labels,
            loc="outside lower center",
            ncols=_legend_columns(labels, width_in, most=most),
            fontsize=8.5,
            title=legend_title,
            title_fontsize=8,
            frameon=False,
        )
    if title:
        figure.suptitle(title, fontsize=title_size)
    return _save(figure, rows, png_path)


def _column(rows: Rows, name: str) -> list[float]:
    return [float(row[name]) for row in rows]  # type: ignore[arg-type]


def plot_rate_distance(
    rows: Rows,
    png_path: str | Path,
    *,
    num_uavs: int,
    total_power_w: float,
    single_power_w: float,
    references: Sequence[tuple[str, float, float]] = (),
    title: str | None = None,
) -> tuple[Path, Path]:
    """Transmission rate of a CB array and of one UAV versus BS distance (paper Fig. 3).

    Args:
        rows: columns ``distance_m``, ``gain_cb``, ``rate_bps_cb``, ``rate_bps_single``.
        png_path: where to save the PNG; the CSV goes beside it.
        num_uavs: array size N (legend).
        total_power_w: total transmit power of the array [W] (legend).
        single_power_w: transmit power of the single UAV [W] (legend).
        references: ``(label, rate_bps, distance_m)`` points to mark on the CB curve.
        title: axes title.

    Returns:
        ``(png_path, csv_path)``.
    """
    distance_km = [d / 1e3 for d in _column(rows, "distance_m")]
    gains = _column(rows, "gain_cb")
    figure, axes = _new_axes()
    axes.loglog(
        distance_km,
        _column(rows, "rate_bps_cb"),
        color="C0",
        linewidth=2.0,
        label=(
            f"CB, N = {num_uavs} UAVs (G = {min(gains):.2f}"
            + (f"-{max(gains):.2f}" if max(gains) - min(gains) > 5e-3 else "")
            + f", $P_t$ = {total_power_w:g} W)"
        ),
    )
    axes.loglog(
        distance_km,
        _column(rows, "rate_bps_single"),
        color="C1",
        linewidth=2.0,
        linestyle="--",
        label=f"single UAV (G = 1, $P_t$ = {single_power_w:g} W)",
    )
    left = distance_km[0]
    bottom = min(_column(rows, "rate_bps_single"))
    for index, (label, rate_bps, distance_m) in enumerate(references):
        x = distance_m / 1e3
        axes.plot([left, x], [rate_bps, rate_bps], color="0.45", linestyle=":", linewidth=1.0)
        axes.plot([x, x], [bottom, rate_bps], color="0.45", linestyle=":", linewidth=1.0)
        axes.plot(
            x,
            rate_bps,
            marker="o",
            color="C3",
            markersize=6,
            zorder=3,
            label="paper Table III, LAA rates" if index == 0 else None,
        )
        # The CB curve falls with distance: above-right and below-left of a point are clear.
        right_side = x < math.sqrt(left * distance_km[-1])
        axes.annotate(
            f"{label}: {rate_bps / 1e6:.3g} Mbit/s\nat {x:.2f} km",
            xy=(x, rate_bps),
            xytext=(8, 6) if right_side else (-8, -10),
            textcoords="offset points",
            ha="left" if right_side else "right",
            va="bottom" if right_side else "top",
            fontsize=8.5,
            color="C3",
        )
    axes.set_xlim(left, distance_km[-1])
    ticks = [t for t in _ROUND_TICKS if left <= t <= distance_km[-1]]
    axes.xaxis.set_major_locator(FixedLocator(ticks))
    axes.xaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
    axes.xaxis.set_minor_formatter(NullFormatter())
    axes.set_xlabel("Horizontal distance from array centre to BS (km)")
    axes.set_ylabel("Transmission rate (bit/s)")
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(loc="lower left", fontsize=9)
    return _save(figure, rows, png_path)


def plot_power_speed(
    rows: Rows,
    png_path: str | Path,
    *,
    v_me_mps: float,
    v_mr_mps: float,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Propulsion power of horizontal and vertical flight versus speed (paper Fig. 2).

    Args:
        rows: columns ``speed_mps``, ``power_w_horizontal``, ``power_w_climb_heuristic``,
            ``power_w_descent_heuristic``, ``power_w_climb_momentum``,
            ``power_w_descent_momentum``; the speeds must include ``v_me_mps`` and ``v_mr_mps``.
        png_path: where to save the PNG; the CSV goes beside it.
        v_me_mps: maximum-endurance speed argmin P(v) [m/s] (marked).
        v_mr_mps: maximum-range speed argmin P(v) / v [m/s] (marked, with the tangent from 0).
        title: axes title.

    Returns:
        ``(png_path, csv_path)``.
    """
    speed = _column(rows, "speed_mps")
    horizontal = _column(rows, "power_w_horizontal")
    curves = (
        ("power_w_climb_heuristic", "climb, heuristic: $P(v) + mgv$", "C3", "-"),
        ("power_w_climb_momentum", "climb, momentum theory", "C3", "--"),
        ("power_w_descent_heuristic", "descent, heuristic: $P(v)$ (no recovery)", "C0", ":"),
        ("power_w_descent_momentum", "descent, momentum theory (no recovery)", "C0", "--"),
    )
    figure, axes = _new_axes()
    axes.plot(
        speed,
        horizontal,
        color="black",
        linewidth=2.2,
        label=f"horizontal: $P(v)$ (Eq. 7), hover $P(0)$ = {horizontal[0]:.1f} W",
    )
    for name, label, color, style in curves:
        axes.plot(
            speed, _column(rows, name), color=color, linestyle=style, linewidth=1.8, label=label
        )
    power_at = dict(zip(speed, horizontal, strict=True))
    p_me, p_mr = power_at[v_me_mps], power_at[v_mr_mps]
    slope = p_mr / v_mr_mps
    tangent_end = min(speed[-1], 1.25 * v_mr_mps)
    axes.plot(
        [0.0, tangent_end],
        [0.0, slope * tangent_end],
        color="0.4",
        linestyle="-.",
        linewidth=1.0,
        label="tangent from origin (min energy per metre)",
    )
    axes.plot(
        v_me_mps,
        p_me,
        marker="o",
        color="C2",
        markersize=8,
        zorder=4,
        linestyle="none",
        label=f"$V_{{me}}$ = {v_me_mps:.2f} m/s (min power)",
    )
    axes.plot(
        v_mr_mps,
        p_mr,
        marker="s",
        color="C4",
        markersize=8,
        zorder=4,
        linestyle="none",
        label=f"$V_{{mr}}$ = {v_mr_mps:.2f} m/s (min J/m)",
    )
    axes.annotate(
        f"{p_me:.1f} W",
        xy=(v_me_mps, p_me),
        xytext=(0, 9),
        textcoords="offset points",
        ha="center",
        fontsize=8.5,
        color="C2",
    )
    axes.annotate(
        f"{p_mr:.1f} W",
        xy=(v_mr_mps, p_mr),
        xytext=(14, -12),
        textcoords="offset points",
        ha="left",
        fontsize=8.5,
        color="C4",
    )
    top = max(max(_column(rows, name)) for name, *_ in curves)
    axes.set_xlim(speed[0], speed[-1])
    axes.set_ylim(0.0, 1.05 * max(top, max(horizontal)))
    axes.set_xlabel("Speed $v$ (m/s)")
    axes.set_ylabel("Propulsion power (W = J/s)")
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(loc="upper left", fontsize=8.5)
    return _save(figure, rows, png_path)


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

_LINESTYLES = ("-", "--", "-.", ":")


def _methods(rows: Rows, key: str = "method") -> list[str]:
    return list(dict.fromkeys(str(row[key]) for row in rows))


def _colors(methods: Sequence[str], given: Mapping[str, str] | None = None) -> dict[str, str]:
    """``given`` colours where named, else :data:`PALETTE` in order of first appearance."""
    return {
        method: (given or {}).get(method, PALETTE[index % len(PALETTE)])
        for index, method in enumerate(methods)
    }


def palette_for(methods: Sequence[str]) -> dict[str, str]:
    """:data:`PALETTE` colours by place in ``methods``: pass the result as ``colors=`` so that a
    method keeps its colour in every figure, whatever subset a figure draws."""
    return _colors(methods)


def _legend_columns(labels: Sequence[str], width_in: float, most: int = 3) -> int:
    """Legend columns (at most ``most``) whose labels fit ``width_in`` at 8.5 pt."""
    longest = max((len(label) for label in labels), default=1)
    per_column_in = 0.068 * longest + 0.55  # ~0.068 in per character plus the line sample
    return max(1, min(most, len(labels), int(width_in // per_column_in)))


def _grid(count: int, max_columns: int) -> tuple[int, int]:
    columns = min(count, max_columns)
    return math.ceil(count / columns), columns


def _band_line(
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
        x, _column(rows, "ci_low"), _column(rows, "ci_high"), color=color, alpha=alpha, linewidth=0
    )
    axes.plot(
        x,
        _column(rows, "mean"),
        color=color,
        linestyle=_LINESTYLES[index // len(PALETTE) % len(_LINESTYLES)],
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
) -> tuple[Path, Path]:
    """Learning curves of several methods on one axes: mean over seeds, shaded 95 % band.

    Args:
        rows: columns ``method``, ``epoch``, ``mean``, ``ci_low``, ``ci_high``, ``n_seeds``
            (one row per method and epoch, as :func:`uavcb.experiments.aggregate.curve_rows`).
        png_path: where to save the PNG; the CSV goes beside it.
        ylabel: y-axis label with its unit.
        title: axes title.
        xlabel: x-axis label.
        log_y: logarithmic y axis (ignored when a value is not positive).
        colors: method -> colour (the same method, the same colour in every figure); others
            take :data:`PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    figure, axes = _new_axes()
    methods = _methods(rows)
    palette = _colors(methods, colors)
    positive = all(float(row["ci_low"]) > 0 for row in rows)  # type: ignore[arg-type]
    for index, method in enumerate(methods):
        mine = [row for row in rows if row["method"] == method]
        epochs = _column(mine, "epoch")
        seeds = int(mine[0]["n_seeds"])  # type: ignore[call-overload]
        _band_line(
            axes, epochs, mine, palette[method], index, f"{method} (n = {seeds})", alpha=0.18
        )
    if log_y and positive and rows:
        axes.set_yscale("log")
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        axes.yaxis.set_major_formatter(plain)
        axes.yaxis.set_minor_formatter(plain)
        axes.tick_params(axis="y", which="minor", labelsize=7.5)
    if rows:
        epochs = _column(rows, "epoch")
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
            ncols=_legend_columns(labels, _FIGSIZE_IN[0]),
            fontsize=8.5,
            title="mean over seeds, shaded: 95 % bootstrap CI",
            title_fontsize=8,
            frameon=False,
        )
    return _save(figure, rows, png_path)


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
    panels = _methods(rows, "panel")
    methods = _methods(rows)
    palette = _colors(methods, colors)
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
            low, high = float(row["ci_low"]), float(row["ci_high"])  # type: ignore[arg-type]
            estimate = float(row["estimate"])  # type: ignore[arg-type]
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
            reference = float(row.get("reference", math.nan))  # type: ignore[arg-type]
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
    return _save(figure, rows, png_path)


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
    methods = _methods(rows)
    nrows, ncols = _grid(max(len(methods), 1), max_columns)
    figure = Figure(figsize=(3.6 * ncols, 3.4 * nrows + 0.6), layout="constrained")
    FigureCanvasAgg(figure)
    markers = ("o", "s", "^", "D", "v")
    stage_colors = ("0.45", PALETTE[0], PALETTE[4], PALETTE[2], PALETTE[1])
    xs, ys = _column(rows, "x_m"), _column(rows, "y_m")
    reach = max((abs(v) for v in (*xs, *ys)), default=1.0) * 1.05
    for index, method in enumerate(methods):
        axes = figure.add_subplot(nrows, ncols, index + 1, projection="3d")
        mine = [row for row in rows if row["method"] == method]
        by_uav: dict[object, dict[str, tuple[float, float, float]]] = {}
        for row in mine:
            by_uav.setdefault(row["uav"], {})[str(row["stage"])] = (
                float(row["x_m"]),  # type: ignore[arg-type]
                float(row["y_m"]),  # type: ignore[arg-type]
                float(row["z_m"]),  # type: ignore[arg-type]
            )
        for points in by_uav.values():
            for here, there in zip(stages, stages[1:], strict=False):
                if here in points and there in points:
                    (x0, y0, z0), (x1, y1, z1) = points[here], points[there]
                    axes.plot([x0, x1, x1], [y0, y1, y1], [z0, z0, z1], color="0.6", linewidth=0.7)
        low_z = min(_column(rows, "z_m")) if z_range_m is None else z_range_m[0]
        for position, stage in enumerate(stages):
            at = [row for row in mine if row["stage"] == stage]
            axes.scatter(
                _column(at, "x_m"),
                _column(at, "y_m"),
                _column(at, "z_m"),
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
    return _save(figure, rows, png_path)


def plot_formations_top_view(
    rows: Rows,
    png_path: str | Path,
    *,
    box_half_m: float,
    bs_xy_m: tuple[float, float] | None = None,
    titles: Mapping[str, str] | None = None,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Top view of formations, one panel per method (paper Fig. 8).

    The formation's UAVs are coloured by altitude and sized by excitation weight; the start
    positions are hollow grey circles joined to the formation slots; an arrow points toward
    the BS.

    Args:
        rows: columns ``method``, ``uav``, ``stage`` (``start`` or ``formation``), ``x_m``,
            ``y_m``, ``z_m``, ``weight``.
        png_path: where to save the PNG; the CSV goes beside it.
        box_half_m: half side L / 2 of the flight box [m] (the box is outlined).
        bs_xy_m: horizontal BS position [m] (its direction is drawn).
        titles: method -> panel title (e.g. with the leg's rate and energy).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    methods = _methods(rows)
    figure = Figure(figsize=(3.7 * max(len(methods), 1) + 0.9, 4.1), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.subplots(1, max(len(methods), 1), sharey=True, squeeze=False)[0]
    formation = [row for row in rows if row["stage"] == "formation"]
    heights = _column(formation, "z_m") or [0.0, 1.0]
    z_low, z_high = min(heights), max(heights)
    if z_high - z_low < 1e-6:
        z_low, z_high = z_low - 1.0, z_high + 1.0
    mappable = None
    for axes, method in zip(grid, methods, strict=False):
        mine = {row["uav"]: row for row in formation if row["method"] == method}
        starts = {
            row["uav"]: row for row in rows if row["method"] == method and row["stage"] == "start"
        }
        for uav, start in starts.items():
            if uav in mine:
                axes.plot(
                    [float(start["x_m"]), float(mine[uav]["x_m"])],  # type: ignore[arg-type]
                    [float(start["y_m"]), float(mine[uav]["y_m"])],  # type: ignore[arg-type]
                    color="0.75",
                    linewidth=0.6,
                    zorder=1,
                )
        start_rows = list(starts.values())
        axes.scatter(
            _column(start_rows, "x_m"),
            _column(start_rows, "y_m"),
            s=18,
            facecolors="none",
            edgecolors="0.55",
            linewidths=0.8,
            label="start",
            zorder=2,
        )
        slots = list(mine.values())
        mappable = axes.scatter(
            _column(slots, "x_m"),
            _column(slots, "y_m"),
            c=_column(slots, "z_m"),
            s=[12 + 40 * w for w in _column(slots, "weight")],
            cmap="viridis",
            vmin=z_low,
            vmax=z_high,
            edgecolors="black",
            linewidths=0.5,
            label="formation",
            zorder=3,
        )
        half = box_half_m
        axes.plot(
            [-half, half, half, -half, -half],
            [-half, -half, half, half, -half],
            color="0.3",
            linewidth=0.8,
            linestyle="--",
        )
        if bs_xy_m is not None:
            # A compass in the top-left corner (equal aspect: directions are true).
            norm = math.hypot(*bs_xy_m) or 1.0
            ux, uy = bs_xy_m[0] / norm, bs_xy_m[1] / norm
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
        axes.set_xlim(-1.08 * half, 1.08 * half)
        axes.set_ylim(-1.08 * half, 1.08 * half)
        axes.set_aspect("equal")
        axes.grid(True, alpha=0.3)
        axes.set_xlabel("x (m)")
        axes.set_title((titles or {}).get(method, method), fontsize=9)
    grid[0].set_ylabel("y (m)")
    if mappable is not None:
        figure.colorbar(mappable, ax=list(grid), label="altitude z (m)", shrink=0.85)
        grid[0].legend(loc="lower left", fontsize=7.5, markerscale=0.8)
    if title:
        figure.suptitle(title, fontsize=10)
    return _save(figure, rows, png_path)


def save_table_markdown(
    rows: Rows, path: str | Path, columns: Sequence[tuple[str, str]] | None = None
) -> Path:
    """Write ``rows`` as a GitHub-flavoured markdown table.

    Args:
        rows: the table rows; values are written with ``str`` (format them before).
        path: the ``.md`` file (parent folders are created).
        columns: ``(header, key)`` pairs; default every key, in first-seen order.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if columns is None:
        columns = [(name, name) for name in dict.fromkeys(n for row in rows for n in row)]
    lines = [
        "| " + " | ".join(header for header, _ in columns) + " |",
        "|" + "|".join("---" for _ in columns) + "|",
        *("| " + " | ".join(str(row.get(key, "")) for _, key in columns) + " |" for row in rows),
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- physical studies


def _figure(width_in: float, height_in: float) -> Figure:
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _gridded(axes: Axes) -> Axes:
    axes.grid(True, which="major", alpha=0.5)
    axes.grid(True, which="minor", alpha=0.15)
    return axes


def plot_phase_error(
    rows: Rows, png_path: str | Path, *, draws: int, title: str | None = None
) -> tuple[Path, Path]:
    """Rate under von Mises phase errors versus their concentration gamma (paper Fig. 10).

    One panel per mission leg; per method the Monte-Carlo mean rate (markers, 95 % confidence
    interval as error bars), the 2.5-97.5 % spread of the draws (band), the rate at the
    closed-form expected gain (dashed) and the perfectly synchronised rate (dotted).

    Args:
        rows: columns ``method``, ``leg``, ``bs_distance_m``, ``gamma``, ``rate_bps_perfect``,
            ``rate_bps_mc_mean``, ``rate_bps_mc_ci_low``, ``rate_bps_mc_ci_high``,
            ``rate_bps_mc_p2_5``, ``rate_bps_mc_p97_5``, ``rate_bps_at_expected_gain``.
        png_path: where to save the PNG; the CSV goes beside it.
        draws: Monte-Carlo draws per gamma (legend).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    legs = list(dict.fromkeys(int(row["leg"]) for row in rows))  # type: ignore[call-overload]
    methods = _methods(rows)
    colors = _colors(methods)
    markers = dict(zip(methods, ("o", "s", "^", "D", "v", "P", "X", "*"), strict=False))
    figure = _figure(5.6 * len(legs) + 0.4, 4.6)
    panels = figure.subplots(1, len(legs), squeeze=False)[0]
    for axes, leg in zip(panels, legs, strict=True):
        _gridded(axes)
        own = [row for row in rows if int(row["leg"]) == leg]  # type: ignore[call-overload]
        for index, method in enumerate(methods):
            mine = [row for row in own if row["method"] == method]
            color = colors[method]
            gamma = _column(mine, "gamma")
            mean = [v / 1e6 for v in _column(mine, "rate_bps_mc_mean")]
            low = [v / 1e6 for v in _column(mine, "rate_bps_mc_ci_low")]
            high = [v / 1e6 for v in _column(mine, "rate_bps_mc_ci_high")]
            if index == 0:  # the spread is alike for every method: one band keeps it legible
                axes.fill_between(
                    gamma,
                    [v / 1e6 for v in _column(mine, "rate_bps_mc_p2_5")],
                    [v / 1e6 for v in _column(mine, "rate_bps_mc_p97_5")],
                    color=color,
                    alpha=0.13,
                    linewidth=0,
                    label=f"{method}: 2.5-97.5 % of the {draws} draws",
                )
            axes.errorbar(
                gamma,
                mean,
                yerr=[
                    [m - lo for m, lo in zip(mean, low, strict=True)],
                    [hi - m for m, hi in zip(mean, high, strict=True)],
                ],
                color=color,
                marker=markers[method],
                markersize=4.5,
                linewidth=1.5,
                capsize=2.5,
                label=f"{method}: Monte-Carlo mean rate (95 % CI)",
            )
            axes.plot(
                gamma,
                [v / 1e6 for v in _column(mine, "rate_bps_at_expected_gain")],
                color=color,
                linestyle="--",
                linewidth=1.1,
            )
            perfect = float(mine[0]["rate_bps_perfect"]) / 1e6  # type: ignore[arg-type]
            axes.axhline(perfect, color=color, linestyle=":", linewidth=1.1)
        distance_km = float(own[0]["bs_distance_m"]) / 1e3  # type: ignore[arg-type]
        axes.set_xscale("log")
        low_gamma, high_gamma = min(_column(own, "gamma")), max(_column(own, "gamma"))
        axes.set_xlim(low_gamma, high_gamma)
        ticks = [t for t in _ROUND_TICKS if low_gamma <= t <= high_gamma]
        axes.xaxis.set_major_locator(FixedLocator(ticks))
        axes.xaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
        axes.xaxis.set_minor_formatter(NullFormatter())
        axes.set_ylim(bottom=0.0)
        axes.set_xlabel(r"Phase-error concentration $\gamma$ ($\approx 1/\sigma^2$, rad$^{-2}$)")
        axes.set_ylabel("Transmission rate (Mbit/s)")
        axes.set_title(f"Leg {leg}: BS {leg} at {distance_km:.2f} km", fontsize=10)
    legend = panels[-1]
    legend.plot(
        [], [], color="0.3", linestyle="--", linewidth=1.1, label="rate at closed-form E[G]"
    )
    legend.plot([], [], color="0.3", linestyle=":", linewidth=1.1, label="perfect synchronisation")
    legend.legend(loc="lower right", fontsize=7.5)
    if title:
        figure.suptitle(title, fontsize=10.5)
    return _save(figure, rows, png_path)


def plot_sync_energy(
    energy_rows: Rows,
    convergence_rows: Rows,
    png_path: str | Path,
    *,
    num_uavs: int,
    paper_generations: int = 100,
    converged_generation: int = -1,
    budget_j: float = 1.0,
    title: str | None = None,
) -> tuple[Path, Path, Path]:
    """Energy of closed- and open-loop synchronisation, and the closed loop's convergence
    (paper Fig. 11).

    Args:
        energy_rows: columns ``leg``, ``bs_distance_m``, ``generation``, ``closed_uav_cum_j``,
            ``closed_bs_cum_j``, ``open_cum_j`` (and per-generation values).
        convergence_rows: columns ``generation`` and, per perturbation law p,
            ``power_norm_mean_<p>``, ``power_norm_p05_<p>``, ``power_norm_p95_<p>``.
        png_path: where to save the PNG; the energy CSV goes beside it, the convergence CSV
            as ``<stem>_convergence.csv``.
        num_uavs: N (titles).
        paper_generations: the paper's generation count, marked.
        converged_generation: generation where the mean power reaches 95 % (marked if > 0).
        budget_j: the energy bound to draw [J].
        title: figure title.

    Returns:
        ``(png_path, energy_csv_path, convergence_csv_path)``.
    """
    figure = _figure(15.0, 4.6)
    closed, opened, converging = (_gridded(axes) for axes in figure.subplots(1, 3))
    legs = list(dict.fromkeys(int(row["leg"]) for row in energy_rows))  # type: ignore[call-overload]
    per_leg = {
        leg: [row for row in energy_rows if int(row["leg"]) == leg]  # type: ignore[call-overload]
        for leg in legs
    }
    series = (
        (closed, "closed_bs_cum_j", PALETTE[1], "BS sends the feedback"),
        (closed, "closed_uav_cum_j", PALETTE[0], "UAVs: pilots + feedback reception"),
        (opened, "open_cum_j", PALETTE[2], f"master beacon + {num_uavs - 1} slaves receive"),
    )
    for axes, key, color, what in series:
        curves: dict[tuple[float, ...], list[int]] = {}
        for leg, own in per_leg.items():  # legs with equal energies share one curve
            curves.setdefault(tuple(_column(own, key)), []).append(leg)
        for index, (values, shared) in enumerate(curves.items()):
            own = per_leg[shared[0]]
            where = ", ".join(
                f"{float(per_leg[leg][0]['bs_distance_m']) / 1e3:.2f} km"  # type: ignore[arg-type]
                for leg in shared
            )
            names = (
                "legs " + " & ".join(map(str, shared)) if len(shared) > 1 else f"leg {shared[0]}"
            )
            axes.plot(
                _column(own, "generation"),
                values,
                color=color,
                linestyle=_LINESTYLES[index % len(_LINESTYLES)],
                linewidth=1.8,
                label=f"{what}, {names}" + (f" ({where})" if key == "closed_bs_cum_j" else ""),
            )
    for axes, name in (
        (closed, "(a) Closed loop: one-bit feedback"),
        (opened, "(b) Open loop: master-slave"),
    ):
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.axhline(
            budget_j, color="black", linewidth=1.6, label=f"{budget_j:g} J (paper's bound)"
        )
        axes.axvline(
            paper_generations,
            color="0.35",
            linewidth=1.0,
            linestyle="-.",
            label=f"{paper_generations} generations (paper)",
        )
        if converged_generation > 0:
            axes.axvline(
                converged_generation,
                color="0.35",
                linewidth=1.0,
                linestyle=":",
                label=f"95 % coherent ({converged_generation} gen.)",
            )
        axes.set_xlabel("Generation (feedback iterations / beacon rounds)")
        axes.set_ylabel("Cumulative energy (J)")
        axes.set_title(name, fontsize=10)
        axes.legend(
            loc="upper left" if axes is closed else "lower right", fontsize=7.5, framealpha=0.9
        )
    laws = [
        key.removeprefix("power_norm_mean_")
        for key in convergence_rows[0]
        if key.startswith("power_norm_mean_")
    ]
    generation = _column(convergence_rows, "generation")
    for index, law in enumerate(laws):
        color = PALETTE[(index + 3) % len(PALETTE)]
        converging.fill_between(
            generation,
            _column(convergence_rows, f"power_norm_p05_{law}"),
            _column(convergence_rows, f"power_norm_p95_{law}"),
            color=color,
            alpha=0.18,
            linewidth=0,
        )
        converging.plot(
            generation,
            _column(convergence_rows, f"power_norm_mean_{law}"),
            color=color,
            linestyle=_LINESTYLES[index % len(_LINESTYLES)],
            linewidth=3.0 if index == 0 else 1.6,
            label=f"{law.replace('_', ' ')} perturbation: mean (band 5-95 %)",
        )
    converging.axhline(
        1.0, color="0.2", linewidth=1.0, linestyle="--", label=r"coherent sum $(\sum I)^2$"
    )
    converging.axhline(
        1.0 / num_uavs, color="0.5", linewidth=1.0, linestyle=":", label=r"random phases $\sum I^2$"
    )
    converging.axvline(paper_generations, color="0.35", linewidth=1.0, linestyle="-.")
    if converged_generation > 0:
        converging.axvline(converged_generation, color="0.35", linewidth=1.0, linestyle=":")
    converging.set_xscale("log")
    converging.set_xlim(1, generation[-1])
    converging.set_ylim(0.0, 1.05)
    converging.set_xlabel("Generation (generation 0: random phases, not shown)")
    converging.set_ylabel(r"Received power / $(\sum I)^2$")
    converging.set_title(f"(c) One-bit feedback convergence, N = {num_uavs}", fontsize=10)
    converging.legend(loc="upper left", fontsize=7.5, framealpha=0.9)
    if title:
        figure.suptitle(title, fontsize=10.5)
    png, energy_csv = _save(figure, energy_rows, png_path)
    convergence_csv = save_table_csv(convergence_rows, png.with_name(f"{png.stem}_convergence.csv"))
    return png, energy_csv, convergence_csv


def _psl_text(psl_db: float) -> str:
    shown = 0.0 if abs(psl_db) < 0.05 else psl_db  # no "-0.0"
    return f"{shown:.1f} dB" + (" (grating lobe)" if psl_db > -0.5 else "")


def _cut_panels(
    full: Axes, zoom: Axes, cut: Mapping[str, object], name: str, scale: float = 1.0
) -> None:
    """One pattern cut over its whole range (with the BS and the PSL), and zoomed on the main
    lobe (with its -3 dB width); ``scale`` converts the zoom's width to an arc (legend)."""
    angle = [math.degrees(a) for a in cut["angle_rad"]]  # type: ignore[attr-defined]
    power = list(cut["power_db"])  # type: ignore[call-overload]
    steer = math.degrees(float(cut["steer_rad"]))  # type: ignore[arg-type]
    low, high = (math.degrees(e) for e in cut["main_lobe_rad"])  # type: ignore[attr-defined]
    hpbw = math.degrees(float(cut["hpbw_rad"]))  # type: ignore[arg-type]
    psl = float(cut["psl_db"])  # type: ignore[arg-type]
    full.plot(angle, power, color=PALETTE[0], linewidth=0.6, rasterized=True)
    for axes in (full, zoom):
        axes.axvline(
            steer, color=PALETTE[4], linewidth=1.0, linestyle="--", label=f"BS at {steer:.2f}°"
        )
        axes.set_ylabel(r"$|AF|^2 / (\sum I)^2$ (dB)")
        axes.set_xlabel(f"{name} (deg)")
    if math.isfinite(psl):
        psl_at = math.degrees(float(cut["psl_rad"]))  # type: ignore[arg-type]
        full.plot(
            psl_at,
            psl,
            marker="v",
            color=PALETTE[1],
            markersize=7,
            linestyle="none",
            label=f"peak side lobe {_psl_text(psl)} at {psl_at:.1f}°",
        )
    full.set_xlim(angle[0], angle[-1])
    full.set_ylim(-40.0, 4.0)
    full.legend(loc="upper right", fontsize=7.5, framealpha=0.9)
    half = max(4.0 * hpbw, 0.05)
    window = [(a, p) for a, p in zip(angle, power, strict=True) if abs(a - steer) <= half]
    zoom.plot([a for a, _ in window], [p for _, p in window], color=PALETTE[0], linewidth=1.2)
    zoom.axhline(-3.0, color="0.4", linewidth=0.9, linestyle=":", label="-3 dB")
    arc = f" ({hpbw * scale:.3g}° of arc)" if abs(scale - 1.0) > 1e-3 else ""
    zoom.axvspan(
        low, high, color=PALETTE[2], alpha=0.25, label=f"main lobe, -3 dB width {hpbw:.3g}°{arc}"
    )
    zoom.set_xlim(max(steer - half, angle[0]), min(steer + half, angle[-1]))
    zoom.set_ylim(-30.0, 2.0)
    zoom.legend(loc="lower right", fontsize=7.5, framealpha=0.9)


def plot_beam_pattern(
    cuts: Mapping[str, Mapping[str, object]],
    uv_map: Mapping[str, object],
    local_map: Mapping[str, object],
    png_path: str | Path,
    *,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Beam pattern of a steered formation in dB: two cuts (whole and zoomed), two maps.

    Args:
        cuts: ``{"theta": cut, "phi": cut}``, each with ``angle_rad`` and ``power_db`` arrays
            and ``steer_rad``, ``main_lobe_rad`` (two edges), ``hpbw_rad``, ``hpbw_arc_rad``,
            ``psl_db``, ``psl_rad`` (as :class:`uavcb.experiments.patterns.PatternCut`).
        uv_map: ``u``, ``v`` (1-D grids), ``power_db`` (``[v, u]``, NaN outside the disc),
            ``bs_uv`` (the BS's (u, v)) of the lower hemisphere.
        local_map: ``theta_rad``, ``phi_rad`` (1-D grids), ``power_db`` (``[theta, phi]``)
            around the BS.
        png_path: where to save the PNG; the cuts go beside it as CSV (axis, angle_deg to
            1e-7 deg, power_db to 1e-4 dB).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    figure = _figure(15.5, 8.6)
    panels = figure.subplot_mosaic(
        [["theta", "phi", "uv"], ["theta_zoom", "phi_zoom", "local"]],
        width_ratios=(1.0, 1.0, 0.95),
    )
    for axes in panels.values():
        _gridded(axes)
    phi_cut = cuts["phi"]
    arc = float(phi_cut["hpbw_arc_rad"]) / max(float(phi_cut["hpbw_rad"]), 1e-300)  # type: ignore[arg-type]
    _cut_panels(
        panels["theta"], panels["theta_zoom"], cuts["theta"], r"Polar angle $\theta$ at $\phi_{BS}$"
    )
    _cut_panels(panels["phi"], panels["phi_zoom"], phi_cut, r"Azimuth $\phi$ at $\theta_{BS}$", arc)
    panels["theta"].set_title(
        r"(a) $\theta$ cut through the BS ($\theta$ from zenith)", fontsize=10
    )
    panels["phi"].set_title(r"(b) $\phi$ cut through the BS", fontsize=10)
    panels["theta_zoom"].set_title("(d) main lobe of (a)", fontsize=10)
    panels["phi_zoom"].set_title("(e) main lobe of (b)", fontsize=10)
    u, v = uv_map["u"], uv_map["v"]
    image = panels["uv"].imshow(
        uv_map["power_db"],
        origin="lower",
        extent=(u[0], u[-1], v[0], v[-1]),  # type: ignore[index]
        vmin=-30.0,
        vmax=0.0,
        cmap="viridis",
        interpolation="nearest",
        rasterized=True,
    )
    bs_u, bs_v = uv_map["bs_uv"]  # type: ignore[misc]
    panels["uv"].plot(
        bs_u,
        bs_v,
        marker="x",
        color=PALETTE[4],
        markersize=10,
        markeredgewidth=2.2,
        linestyle="none",
        label="BS direction",
    )
    panels["uv"].set_aspect("equal")
    panels["uv"].grid(False)
    panels["uv"].set_xlabel(r"$u = \sin\theta\cos\phi$")
    panels["uv"].set_ylabel(r"$v = \sin\theta\sin\phi$")
    panels["uv"].set_title("(c) Lower hemisphere (toward the ground)", fontsize=10)
    panels["uv"].legend(loc="upper left", fontsize=7.5)
    theta = [math.degrees(t) for t in local_map["theta_rad"]]  # type: ignore[attr-defined]
    phi = [math.degrees(p) for p in local_map["phi_rad"]]  # type: ignore[attr-defined]
    panels["local"].imshow(
        local_map["power_db"],
        origin="lower",
        extent=(phi[0], phi[-1], theta[0], theta[-1]),
        vmin=-30.0,
        vmax=0.0,
        cmap="viridis",
        aspect="auto",
        interpolation="nearest",
        rasterized=True,
    )
    theta_bs = math.degrees(float(cuts["theta"]["steer_rad"]))  # type: ignore[arg-type]
    phi_bs = (phi[0] + phi[-1]) / 2
    panels["local"].plot(
        phi_bs, theta_bs, marker="x", color=PALETTE[4], markersize=10, markeredgewidth=2.2
    )
    panels["local"].grid(False)
    panels["local"].xaxis.set_major_locator(MaxNLocator(6))
    panels["local"].set_xlabel(r"Azimuth $\phi$ (deg)")
    panels["local"].set_ylabel(r"Polar angle $\theta$ (deg)")
    panels["local"].set_title(r"(f) Around the BS ($\pm$3 half-power widths)", fontsize=10)
    figure.colorbar(
        image,
        ax=[panels["uv"], panels["local"]],
        label=r"$|AF|^2 / (\sum I)^2$ (dB)",
        shrink=0.8,
    )
    if title:
        figure.suptitle(title, fontsize=10.5)
    rows = [
        {"axis": axis, "angle_deg": round(math.degrees(a), 7), "power_db": round(float(p), 4)}
        for axis, cut in cuts.items()
        for a, p in zip(cut["angle_rad"], cut["power_db"], strict=True)  # type: ignore[call-overload]
    ]
    return _save(figure, rows, png_path)


# ----------------------------------------------------------------------------- generalisation


def plot_versus_distance(
    rows: Rows,
    png_path: str | Path,
    *,
    ylabel: str,
    log_y: bool = False,
    shaded_m: tuple[float, float] | None = None,
    shaded_label: str = "training distances",
    legend_title: str = "mean over seeds and tasks, shaded: 95 % bootstrap CI",
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """A metric versus BS distance (log x, in km), one panel per ``panel`` (shared y axis), one
    line per method: the estimate with its confidence interval as a band.

    Args:
        rows: columns ``panel`` (panel title, e.g. the azimuth group), ``method``,
            ``distance_m`` [m], ``mean``, ``ci_low``, ``ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        ylabel: y-axis label with its unit.
        log_y: logarithmic y axis (ignored when an interval bound is not positive).
        shaded_m: ``(low, high)`` distance range shaded on every panel [m] (e.g. training's).
        shaded_label: legend label of the shaded range.
        legend_title: title of the legend (what the lines and bands are).
        title: figure title.
        colors: method -> colour; others take :data:`PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = _methods(rows, "panel")
    methods = _methods(rows)
    palette = _colors(methods, colors)
    figure = _figure(4.4 * max(len(panels), 1) + 0.8, 4.6)
    grid = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    distance_km = [d / 1e3 for d in _column(rows, "distance_m")]
    for axes, panel in zip(grid, panels, strict=False):
        _gridded(axes)
        if shaded_m is not None:
            axes.axvspan(
                shaded_m[0] / 1e3,
                shaded_m[1] / 1e3,
                color="0.92",
                linewidth=0,
                zorder=0,
                label=shaded_label,
            )
        for index, method in enumerate(methods):
            mine = [row for row in rows if row["panel"] == panel and row["method"] == method]
            if not mine:
                continue
            km = [d / 1e3 for d in _column(mine, "distance_m")]
            _band_line(axes, km, mine, palette[method], index, method, marker="o", linewidth=1.6)
        axes.set_xscale("log")
        if distance_km:
            axes.set_xlim(min(distance_km), max(distance_km))
            ticks = [t for t in _ROUND_TICKS if min(distance_km) <= t <= max(distance_km)]
            axes.xaxis.set_major_locator(FixedLocator(ticks))
            axes.xaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
            axes.xaxis.set_minor_formatter(NullFormatter())
        axes.set_xlabel("BS distance from the area centre (km)")
        axes.set_title(panel, fontsize=10)
    if log_y and rows and all(float(row["ci_low"]) > 0 for row in rows):  # type: ignore[arg-type]
        grid[0].set_yscale("log")
    grid[0].set_ylabel(ylabel)
    handles, labels = grid[0].get_legend_handles_labels()
    legend = dict(zip(labels, handles, strict=True))
    width_in = 4.4 * max(len(panels), 1)
    return _finish_figure(figure, rows, png_path, legend, width_in, title, legend_title, most=4)


# ----------------------------------------------------------------------------- scaling


def plot_versus_swarm_size(
    rows: Rows,
    png_path: str | Path,
    *,
    fits: Rows = (),
    log_y: bool = True,
    ylabel: str | None = None,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
    max_columns: int = 3,
) -> tuple[Path, Path]:
    """Quantities versus swarm size N (log x), one panel per ``panel``, one line per ``series``:
    the estimate with its confidence interval as error bars; fitted power laws dashed.

    Args:
        rows: columns ``panel`` (panel title: the quantity with its unit, or a method),
            ``series`` (legend label), ``num_uavs``, ``mean``, ``ci_low``, ``ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        fits: columns ``panel``, ``series``, ``slope`` (exponent k), ``intercept`` (natural
            log of the prefactor a), ``n_min``, ``n_max``: ``a N^k`` is drawn dashed over
            [n_min, n_max] and k labels the series.
        log_y: logarithmic y axes (a panel with a bound <= 0 stays linear).
        ylabel: y-axis label of every panel (when the panel titles do not give the unit).
        title: figure title.
        colors: series -> colour; others take :data:`PALETTE` in order.
        max_columns: panels per row.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = _methods(rows, "panel")
    series = _methods(rows, "series")
    palette = _colors(series, colors)
    fitted = {(str(fit["panel"]), str(fit["series"])): fit for fit in fits}
    nrows, ncols = _grid(max(len(panels), 1), max_columns)
    figure = _figure(4.3 * ncols, 3.5 * nrows + 0.5)
    grid = figure.subplots(nrows, ncols, squeeze=False).ravel()
    sizes = sorted({int(row["num_uavs"]) for row in rows})  # type: ignore[call-overload]
    for axes, panel in zip(grid, panels, strict=False):
        _gridded(axes)
        own = [row for row in rows if row["panel"] == panel]
        for index, name in enumerate(series):
            mine = [row for row in own if row["series"] == name]
            if not mine:
                continue
            n = _column(mine, "num_uavs")
            mean, low, high = (_column(mine, key) for key in ("mean", "ci_low", "ci_high"))
            label = name
            fit = fitted.get((panel, name))
            if fit is not None:
                slope, intercept = float(fit["slope"]), float(fit["intercept"])  # type: ignore[arg-type]
                span = [float(fit["n_min"]), float(fit["n_max"])]  # type: ignore[arg-type]
                axes.plot(
                    span,
                    [math.exp(intercept) * x**slope for x in span],
                    color=palette[name],
                    linestyle="--",
                    linewidth=1.0,
                )
                label = f"{name}: $N^{{{slope:.2f}}}$"
            axes.errorbar(
                n,
                mean,
                yerr=[
                    [m - lo for m, lo in zip(mean, low, strict=True)],
                    [hi - m for m, hi in zip(mean, high, strict=True)],
                ],
                color=palette[name],
                marker="os^Dv"[index % 5],
                markersize=4,
                linewidth=1.4,
                capsize=2.5,
                label=label,
            )
        axes.set_xscale("log")
        axes.xaxis.set_major_locator(FixedLocator(sizes))
        axes.xaxis.set_major_formatter(FixedFormatter([str(n) for n in sizes]))
        axes.xaxis.set_minor_formatter(NullFormatter())
        if log_y and own and all(float(row["ci_low"]) > 0 for row in own):  # type: ignore[arg-type]
            axes.set_yscale("log")
            plain = FuncFormatter(lambda value, _: f"{value:g}")
            decades = math.log10(max(_column(own, "ci_high")) / min(_column(own, "ci_low")))
            axes.yaxis.set_major_formatter(plain)
            axes.yaxis.set_minor_formatter(plain if decades < 1 else NullFormatter())
            axes.tick_params(axis="y", which="minor", labelsize=7)
        axes.set_xlabel("Swarm size N (UAVs)")
        axes.set_title(str(panel), fontsize=9.5)
        if ylabel:
            axes.set_ylabel(ylabel)
        if fitted:  # the exponents differ by panel: a legend under each
            axes.legend(
                fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=2, frameon=False
            )
    for axes in grid[len(panels) :]:
        axes.set_visible(False)
    entries: dict[str, object] = {}
    if series and not fitted:
        for axes in grid:
            for handle, label in zip(*axes.get_legend_handles_labels(), strict=True):
                entries.setdefault(label, handle)
    return _finish_figure(figure, rows, png_path, entries, 4.3 * ncols, title)


# ----------------------------------------------------------------------------- optimality gap


def plot_bar_intervals(
    rows: Rows,
    png_path: str | Path,
    *,
    log_panels: Sequence[str] = (),
    bar_origin: Mapping[str, float] | None = None,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Horizontal bars with confidence intervals, one panel per quantity, one bar per method.

    A bar runs from the panel's origin to the estimate, the whiskers span the interval. With an
    origin at a reference (e.g. 100 % of an optimiser) a bar's length is the gap to it; the
    origin is drawn as a dashed line.

    Args:
        rows: columns ``panel`` (panel title: the quantity with its unit), ``method``,
            ``estimate``, ``ci_low``, ``ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        log_panels: panels with a logarithmic x axis (bars start at the axis' left edge).
        bar_origin: panel -> where its bars start (default 0).
        title: figure title.
        colors: method -> colour; others take :data:`PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = _methods(rows, "panel")
    methods = _methods(rows)
    palette = _colors(methods, colors)
    figure = _figure(3.1 * max(len(panels), 1) + 1.3, 0.36 * len(methods) + 1.6)
    grid = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    for axes, panel in zip(grid, panels, strict=False):
        own = [row for row in rows if row["panel"] == panel]
        if panel in log_panels and min(_column(own, "ci_low")) > 0:
            axes.set_xscale("log")
            origin = min(_column(own, "ci_low")) / 3.0
        else:
            origin = (bar_origin or {}).get(str(panel), 0.0)
            axes.axvline(origin, color="0.35", linestyle="--", linewidth=1.0)
        for row in own:
            position = methods.index(str(row["method"]))
            estimate = float(row["estimate"])  # type: ignore[arg-type]
            low, high = float(row["ci_low"]), float(row["ci_high"])  # type: ignore[arg-type]
            axes.barh(
                position,
                estimate - origin,
                left=origin,
                height=0.62,
                color=palette[str(row["method"])],
                alpha=0.8,
                hatch="//" if position >= len(PALETTE) else None,  # the palette came round
            )
            if high > low:
                axes.errorbar(
                    estimate,
                    position,
                    xerr=[[estimate - low], [high - estimate]],
                    fmt="none",
                    ecolor="black",
                    elinewidth=1.1,
                    capsize=3,
                )
        axes.set_title(str(panel), fontsize=9)
        axes.grid(True, axis="x", which="major", alpha=0.4)
        axes.tick_params(axis="x", labelsize=8)
        axes.margins(x=0.08)
    grid[0].set_yticks(range(len(methods)), methods)
    grid[0].invert_yaxis()
    if title:
        figure.suptitle(title, fontsize=9.5)
    return _save(figure, rows, png_path)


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
        colors: method -> colour; others take :data:`PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    tasks = list(dict.fromkeys(int(row["task"]) for row in rows))  # type: ignore[call-overload]
    points = [row for row in rows if row["kind"] == "method"]
    methods = _methods(points)
    palette = _colors(methods, colors)
    markers = dict(zip(methods, ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">"), strict=False))
    nrows, ncols = _grid(len(tasks), 3)
    figure = _figure(4.2 * ncols + 0.4, 3.6 * nrows + 1.0)
    grid = figure.subplots(nrows, ncols, squeeze=False).ravel()
    for axes, task in zip(grid, tasks, strict=False):
        _gridded(axes)
        front = sorted(
            (row for row in rows if row["task"] == task and row["kind"] == "front"),
            key=lambda row: float(row["total_energy_j"]),  # type: ignore[arg-type]
        )
        axes.plot(
            _column(front, "total_energy_j"),
            [rate / 1e6 for rate in _column(front, "rate_bps")],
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
            violates = float(row.get("violated_pairs", 0.0)) > 0  # type: ignore[arg-type]
            axes.plot(
                float(row["total_energy_j"]),  # type: ignore[arg-type]
                float(row["rate_bps"]) / 1e6,  # type: ignore[arg-type]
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
    if any(float(row.get("violated_pairs", 0.0)) > 0 for row in points):  # type: ignore[arg-type]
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
    return _finish_figure(figure, rows, png_path, entries, 4.2 * ncols, title, title_size=9.5)
