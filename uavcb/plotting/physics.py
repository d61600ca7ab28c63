"""Figures of the physics curves: rate versus BS distance (paper Fig. 3, ``fig:R``) and
propulsion power versus speed (paper Fig. 2, ``fig:E_vs_v``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from uavcb.plotting.figures import Rows, column, log_ticks, new_axes, save_figure
from uavcb.plotting.style import ROUND_TICKS

__all__ = ["plot_power_speed", "plot_rate_distance"]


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
    distance_km = [d / 1e3 for d in column(rows, "distance_m")]
    gains = column(rows, "gain_cb")
    figure, axes = new_axes()
    axes.loglog(
        distance_km,
        column(rows, "rate_bps_cb"),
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
        column(rows, "rate_bps_single"),
        color="C1",
        linewidth=2.0,
        linestyle="--",
        label=f"single UAV (G = 1, $P_t$ = {single_power_w:g} W)",
    )
    left = distance_km[0]
    bottom = min(column(rows, "rate_bps_single"))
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
    log_ticks(axes.xaxis, [t for t in ROUND_TICKS if left <= t <= distance_km[-1]])
    axes.set_xlabel("Horizontal distance from array centre to BS (km)")
    axes.set_ylabel("Transmission rate (bit/s)")
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(loc="lower left", fontsize=9)
    return save_figure(figure, rows, png_path)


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
    speed = column(rows, "speed_mps")
    horizontal = column(rows, "power_w_horizontal")
    curves = (
        ("power_w_climb_heuristic", "climb, heuristic: $P(v) + mgv$", "C3", "-"),
        ("power_w_climb_momentum", "climb, momentum theory", "C3", "--"),
        ("power_w_descent_heuristic", "descent, heuristic: $P(v)$ (no recovery)", "C0", ":"),
        ("power_w_descent_momentum", "descent, momentum theory (no recovery)", "C0", "--"),
    )
    figure, axes = new_axes()
    axes.plot(
        speed,
        horizontal,
        color="black",
        linewidth=2.2,
        label=f"horizontal: $P(v)$ (Eq. 7), hover $P(0)$ = {horizontal[0]:.1f} W",
    )
    for name, label, color, style in curves:
        axes.plot(
            speed, column(rows, name), color=color, linestyle=style, linewidth=1.8, label=label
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
    marked = (
        (v_me_mps, p_me, "o", "C2", "$V_{me}$", "min power", (0, 9), "center"),
        (v_mr_mps, p_mr, "s", "C4", "$V_{mr}$", "min J/m", (14, -12), "left"),
    )
    for v, p, marker, color, name, meaning, offset, align in marked:
        axes.plot(
            v,
            p,
            marker=marker,
            color=color,
            markersize=8,
            zorder=4,
            linestyle="none",
            label=f"{name} = {v:.2f} m/s ({meaning})",
        )
        axes.annotate(
            f"{p:.1f} W",
            xy=(v, p),
            xytext=offset,
            textcoords="offset points",
            ha=align,
            fontsize=8.5,
            color=color,
        )
    top = max(max(column(rows, name)) for name, *_ in curves)
    axes.set_xlim(speed[0], speed[-1])
    axes.set_ylim(0.0, 1.05 * max(top, max(horizontal)))
    axes.set_xlabel("Speed $v$ (m/s)")
    axes.set_ylabel("Propulsion power (W = J/s)")
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(loc="upper left", fontsize=8.5)
    return save_figure(figure, rows, png_path)
