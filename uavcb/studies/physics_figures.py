"""Data of the paper's two physics figures, computed from the physics API (float64, CPU).

* Fig. 3 (``fig:R``): transmission rate of a CB array of N UAVs versus the horizontal distance of
  the BS (paper Eq. 1-4), next to the rate of a single UAV.
* Fig. 2 (``fig:E_vs_v``): propulsion power of horizontal flight P(v) (paper Eq. 7) and of
  vertical climb and descent under both vertical models, with the maximum-endurance speed
  V_me = argmin P(v) and the maximum-range speed V_mr = argmin P(v) / v.

The functions are pure: a :class:`~uavcb.scenario.Scenario` and a grid in, rows out. A row is a
``dict`` whose keys carry their unit (``distance_m``, ``rate_bps_cb``, ``power_w_horizontal``);
the rows go unchanged into the CSV written next to each figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from matplotlib.ticker import (
    FixedFormatter,
    FixedLocator,
    NullFormatter,
)
from scipy.optimize import brentq
from torch import Tensor

from uavcb.baselines.calibration import PAPER_LAA_RATES_BPS
from uavcb.baselines.geometric import linear_formation
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.physics import (
    array_gain,
    climb_power,
    descent_power,
    direction_to,
    elevation_angle_deg,
    los_probability,
    max_endurance_speed,
    max_range_speed,
    propulsion_power,
    transmission_rate,
)
from uavcb.plotting import (
    ROUND_TICKS,
    Rows,
    column,
    new_axes,
    save_figure,
)
from uavcb.scenario import ChannelParams, Scenario
from uavcb.tables import Column, format_table
from uavcb.validation import check_positive

__all__ = [
    "DEFAULT_DISTANCES_M",
    "DEFAULT_SPEEDS_MPS",
    "MISSION_AZIMUTH_RAD",
    "TABLE_DISTANCES_M",
    "TABLE_SPEEDS_MPS",
    "PowerSpeed",
    "RateDistance",
    "ReferencePoint",
    "Row",
    "distance_at_rate",
    "power_vs_speed",
    "rate_vs_distance",
]

Row = dict[str, float | str]
"""One table row: column name (with its unit) -> value."""

DEFAULT_DISTANCES_M: tuple[float, ...] = tuple(np.geomspace(500.0, 20_000.0, 161).tolist())
"""Horizontal BS distances of Fig. 3 [m]: 0.5-20 km, log-spaced."""
TABLE_DISTANCES_M: tuple[float, ...] = (1_000.0, 2_000.0, 5_000.0, 10_000.0, 20_000.0)
"""Distances of the short table the CLI prints [m]."""
DEFAULT_SPEEDS_MPS: tuple[float, ...] = tuple(np.linspace(0.0, 30.0, 301).tolist())
"""Speeds of Fig. 2 [m/s]: 0-30 m/s in 0.1 m/s steps (V_me and V_mr are added)."""
TABLE_SPEEDS_MPS: tuple[float, ...] = (0.0, 5.0, 20.0, 30.0)
"""Speeds of the short table the CLI prints [m/s] (V_me and V_mr are added)."""
MISSION_AZIMUTH_RAD = math.pi / 4
"""BS azimuth of Fig. 3 [rad]: that of BS 1 in the calibrated mission
(:func:`uavcb.baselines.calibration.calibrate_mission`), so the Table III points of the figure
fall at the mission's BS distances (BS 2 at -3 pi / 4 sees the same LAA gain by symmetry)."""

_DTYPE = torch.float64


@dataclass(frozen=True, kw_only=True)
class ReferencePoint:
    """A rate of the paper and the distance at which our CB curve reaches it."""

    label: str
    """What the rate is (e.g. ``"BS 1 (far)"``)."""
    rate_bps: float
    """The paper's rate [bit/s]."""
    distance_m: float
    """Horizontal distance at which the CB array reaches ``rate_bps`` [m]."""


@dataclass(frozen=True, kw_only=True)
class RateDistance:
    """Rate of a CB array and of a single UAV versus BS distance (paper Fig. 3)."""

    rows: list[Row]
    """Columns: distance_m (horizontal), slant_distance_m, elevation_deg, los_probability,
    gain_cb (linear), rate_bps_cb, rate_bps_single."""
    num_uavs: int
    """Array size N."""
    altitude_m: float
    """Altitude of the array (and of the single UAV) [m]."""
    spacing_m: float
    """Element spacing of the linear array [m]."""
    total_power_w: float
    """Total transmit power of the array, N x per-UAV power [W]."""
    single_power_w: float
    """Transmit power of the single UAV [W]."""
    bandwidth_hz: float
    """Transmission bandwidth [Hz]."""
    references: tuple[ReferencePoint, ...]
    """The paper's Table III LAA rates located on the CB curve."""


@dataclass(frozen=True, kw_only=True)
class PowerSpeed:
    """Propulsion power versus speed, horizontal and vertical (paper Fig. 2)."""

    rows: list[Row]
    """Columns: speed_mps, power_w_horizontal, power_w_climb_heuristic,
    power_w_descent_heuristic, power_w_climb_momentum, power_w_descent_momentum, mark
    (``"V_me"``, ``"V_mr"`` or empty)."""
    v_me_mps: float
    """Maximum-endurance speed argmin P(v) [m/s]."""
    v_mr_mps: float
    """Maximum-range speed argmin P(v) / v [m/s]."""
    mass_kg: float
    """UAV mass used by the vertical models [kg]."""


def _formation(
    scenario: Scenario, altitude_m: float | None, spacing_m: float | None
) -> tuple[Tensor, float, float]:
    """The LAA slots ``[N, 3]`` of :func:`~uavcb.baselines.geometric.linear_formation`, their
    altitude [m] and spacing [m]."""
    positions = linear_formation(scenario, spacing_m=spacing_m, altitude_m=altitude_m, dtype=_DTYPE)
    return positions, float(positions[0, 2]), float(positions[1, 0] - positions[0, 0])


def _rates(
    scenario: Scenario, distances_m: Tensor, positions: Tensor, azimuth_rad: float
) -> dict[str, Tensor]:
    """Every column of Fig. 3 as ``[D]`` tensors (see :class:`RateDistance`)."""
    channel = scenario.channel
    origin = positions.mean(dim=0)
    altitude_m = float(origin[2])
    bs = torch.stack(
        (
            distances_m * math.cos(azimuth_rad),
            distances_m * math.sin(azimuth_rad),
            torch.zeros_like(distances_m),
        ),
        dim=-1,
    )
    theta, phi, slant = direction_to(origin, bs)
    batch = distances_m.shape[0]
    gain = array_gain(
        positions.expand(batch, -1, -1),
        torch.ones(batch, scenario.num_uavs, dtype=_DTYPE),
        theta,
        phi,
        channel.wavelength,
        channel.efficiency,
    )
    elevation = elevation_angle_deg(torch.full_like(distances_m, altitude_m), distances_m)
    single_power = channel.tx_power_per_uav_w
    return {
        "distance_m": distances_m,
        "slant_distance_m": slant,
        "elevation_deg": elevation,
        "los_probability": los_probability(elevation, channel.los_C, channel.los_D),
        "gain_cb": gain,
        "rate_bps_cb": transmission_rate(
            slant, elevation, gain * scenario.total_tx_power_w, **channel.rate_kwargs()
        ),
        "rate_bps_single": transmission_rate(
            slant,
            elevation,
            torch.full_like(slant, channel.efficiency * single_power),
            **channel.rate_kwargs(),
        ),
    }


def _positive_grid(values: Sequence[float] | Tensor, name: str, allow_zero: bool) -> Tensor:
    """``values`` as a flat float64 tensor; ValueError naming ``name`` unless finite and > 0."""
    grid = torch.as_tensor(values, dtype=_DTYPE).reshape(-1)
    valid = (grid >= 0 if allow_zero else grid > 0) & torch.isfinite(grid)
    rule = ">= 0" if allow_zero else "> 0"
    if grid.numel() == 0:
        raise ValueError(f"{name} must hold at least one value {rule}, got none")
    if not bool(valid.all()):
        raise ValueError(f"{name} must be finite and {rule}, got {grid[~valid][:3].tolist()}")
    return grid


def distance_at_rate(
    scenario: Scenario,
    rate_bps: float,
    *,
    altitude_m: float | None = None,
    spacing_m: float | None = None,
    azimuth_rad: float = MISSION_AZIMUTH_RAD,
    bracket_m: tuple[float, float] = (10.0, 1e6),
) -> float:
    """Horizontal distance [m] at which the CB array of :func:`rate_vs_distance` gets ``rate_bps``.

    The rate decreases with distance, so the root is unique; found by Brent's method on
    ``log(distance)``. Raises ValueError if ``rate_bps`` is not reached inside ``bracket_m``.
    """
    positions, _, _ = _formation(scenario, altitude_m, spacing_m)
    return _distance_at_rate(scenario, positions, azimuth_rad, rate_bps, bracket_m)


def _distance_at_rate(
    scenario: Scenario,
    positions: Tensor,
    azimuth_rad: float,
    rate_bps: float,
    bracket_m: tuple[float, float] = (10.0, 1e6),
) -> float:
    def excess(log_distance: float) -> float:
        distance = torch.tensor([math.exp(log_distance)], dtype=_DTYPE)
        rate = _rates(scenario, distance, positions, azimuth_rad)["rate_bps_cb"]
        return math.log(float(rate[0]) / rate_bps)

    low, high = (math.log(b) for b in bracket_m)
    if not excess(low) > 0 > excess(high):
        raise ValueError(f"rate_bps must be reached between {bracket_m} m, got {rate_bps}")
    return math.exp(brentq(excess, low, high, xtol=1e-10))


def rate_vs_distance(
    scenario: Scenario,
    distances_m: Sequence[float] | Tensor = DEFAULT_DISTANCES_M,
    *,
    altitude_m: float | None = None,
    spacing_m: float | None = None,
    azimuth_rad: float = MISSION_AZIMUTH_RAD,
) -> RateDistance:
    """Rate of an N-UAV CB array and of one UAV versus the horizontal BS distance (Fig. 3).

    The array is the LAA baseline (:func:`~uavcb.baselines.geometric.linear_formation`):
    ``scenario.num_uavs`` UAVs on a line along x, spaced ``spacing_m`` (default ``d_min_m``),
    centred above the area centre at ``altitude_m`` (default the middle of [H_min, H_max]),
    uniformly excited (I_i = 1), phases steered toward the BS from the centroid (Eq. 6). Its
    gain is the exact closed form of :func:`uavcb.physics.array_gain`; at d_min = 0.5 m
    (~4.003 lambda at 2.4 GHz) the elements are almost uncoupled and the gain is N to within
    1 % in every direction (16.01 at the default azimuth, 15.84 broadside, for N = 16). The BS
    lies on the ground at ``distances_m`` from the array centre in azimuth ``azimuth_rad``
    (default :data:`MISSION_AZIMUTH_RAD`). Total power N x per-UAV power; the single UAV sits
    at the array centre with the per-UAV power and gain eta. Distance in Eq. 2 is the slant
    distance from the array centre; the elevation angle (Eq. 1) is in degrees. The paper's
    Table III LAA rates are located on the curve (:attr:`RateDistance.references`).

    Args:
        scenario: physical parameters (channel, N, flight box, d_min).
        distances_m: horizontal distances [m], each > 0.
        altitude_m: array altitude [m], within [H_min, H_max].
        spacing_m: element spacing [m], >= d_min and fitting the area.
        azimuth_rad: BS azimuth seen from the array centre [rad].

    Returns:
        :class:`RateDistance`, one row per distance, in the order given.
    """
    grid = _positive_grid(distances_m, "distances_m", allow_zero=False)
    positions, altitude, spacing = _formation(scenario, altitude_m, spacing_m)
    columns = _rates(scenario, grid, positions, azimuth_rad)
    values = {name: column.tolist() for name, column in columns.items()}
    rows: list[Row] = [
        dict(zip(values, row, strict=True)) for row in zip(*values.values(), strict=True)
    ]
    references = tuple(
        ReferencePoint(
            label=label,
            rate_bps=rate,
            distance_m=_distance_at_rate(scenario, positions, azimuth_rad, rate),
        )
        for label, rate in zip(("BS 1 (far)", "BS 2 (near)"), PAPER_LAA_RATES_BPS, strict=True)
    )
    return RateDistance(
        rows=rows,
        num_uavs=scenario.num_uavs,
        altitude_m=altitude,
        spacing_m=spacing,
        total_power_w=scenario.total_tx_power_w,
        single_power_w=scenario.channel.tx_power_per_uav_w,
        bandwidth_hz=scenario.channel.bandwidth_hz,
        references=references,
    )


def power_vs_speed(
    scenario: Scenario, speeds_mps: Sequence[float] | Tensor = DEFAULT_SPEEDS_MPS
) -> PowerSpeed:
    """Horizontal, climb and descent propulsion power versus speed (Fig. 2).

    Horizontal: P(v) of paper Eq. 7. Vertical, both models of :mod:`uavcb.physics.energy`:
    ``heuristic`` (climb P(v) + m g v, descent P(v), paper Eq. 8 as a power) and ``momentum``
    (axial momentum theory). The exact V_me and V_mr are inserted into the speed grid and
    marked in the ``mark`` column.

    Args:
        scenario: the UAV (mass, rotor) of ``scenario.uav``.
        speeds_mps: speeds [m/s], each >= 0.

    Returns:
        :class:`PowerSpeed`, one row per distinct speed, sorted by speed.
    """
    grid = _positive_grid(speeds_mps, "speeds_mps", allow_zero=True)
    rotor = scenario.uav.rotor.as_kwargs()
    mass = scenario.uav.mass_kg
    v_me = max_endurance_speed(**rotor)
    v_mr = max_range_speed(**rotor)
    speeds = torch.unique(torch.cat((grid, torch.tensor([v_me, v_mr], dtype=_DTYPE))))
    columns = {
        "speed_mps": speeds,
        "power_w_horizontal": propulsion_power(speeds, **rotor),
        "power_w_climb_heuristic": climb_power(speeds, mass, "heuristic", **rotor),
        "power_w_descent_heuristic": descent_power(speeds, mass, "heuristic", **rotor),
        "power_w_climb_momentum": climb_power(speeds, mass, "momentum", **rotor),
        "power_w_descent_momentum": descent_power(speeds, mass, "momentum", **rotor),
    }
    values = {name: column.tolist() for name, column in columns.items()}
    marks = {v_me: "V_me", v_mr: "V_mr"}
    rows: list[Row] = []
    for row in zip(*values.values(), strict=True):
        entry: Row = dict(zip(values, row, strict=True))
        entry["mark"] = marks.get(row[0], "")
        rows.append(entry)
    return PowerSpeed(rows=rows, v_me_mps=v_me, v_mr_mps=v_mr, mass_kg=mass)


# ----------------------------------------------------------------------------- figures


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
    ticks = [t for t in ROUND_TICKS if left <= t <= distance_km[-1]]
    axes.xaxis.set_major_locator(FixedLocator(ticks))
    axes.xaxis.set_major_formatter(FixedFormatter([f"{t:g}" for t in ticks]))
    axes.xaxis.set_minor_formatter(NullFormatter())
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
    top = max(max(column(rows, name)) for name, *_ in curves)
    axes.set_xlim(speed[0], speed[-1])
    axes.set_ylim(0.0, 1.05 * max(top, max(horizontal)))
    axes.set_xlabel("Speed $v$ (m/s)")
    axes.set_ylabel("Propulsion power (W = J/s)")
    if title:
        axes.set_title(title, fontsize=10)
    axes.legend(loc="upper left", fontsize=8.5)
    return save_figure(figure, rows, png_path)


# ----------------------------------------------------------------------------- the studies


@dataclass(frozen=True, kw_only=True)
class RateDistanceConfig:
    """Fig. 3: the distance grid and the bandwidth the paper leaves open."""

    bandwidth_hz: float = ChannelParams().bandwidth_hz
    """Transmission bandwidth B [Hz] (the paper gives none; DESIGN.md)."""
    distances_m: tuple[float, ...] = DEFAULT_DISTANCES_M
    """Horizontal BS distances of the figure [m]."""
    table_distances_m: tuple[float, ...] = TABLE_DISTANCES_M
    """Distances of the printed table [m]."""

    def __post_init__(self) -> None:
        check_positive(self, "bandwidth_hz")


@dataclass(frozen=True, kw_only=True)
class RateDistanceResult:
    """The figure's curve, the printed table's rows and the scenario they used."""

    curve: RateDistance
    table: RateDistance
    scenario: Scenario


def _run_rate_distance(config: RateDistanceConfig, context: StudyContext) -> RateDistanceResult:
    scenario = Scenario(channel=ChannelParams(bandwidth_hz=config.bandwidth_hz))
    return RateDistanceResult(
        curve=rate_vs_distance(scenario, config.distances_m),
        table=rate_vs_distance(scenario, config.table_distances_m),
        scenario=scenario,
    )


def _write_rate_distance(result: RateDistanceResult, out_dir: Path) -> list[Path]:
    data, channel = result.curve, result.scenario.channel
    title = (
        f"N = {data.num_uavs} UAVs at {data.altitude_m:g} m, B = {data.bandwidth_hz / 1e6:g} MHz, "
        f"$f_c$ = {channel.carrier_frequency_hz / 1e9:g} GHz, C = {channel.los_C:g}, "
        f"D = {channel.los_D:g}"
    )
    return list(
        plot_rate_distance(
            data.rows,
            out_dir / "rate_distance.png",
            num_uavs=data.num_uavs,
            total_power_w=data.total_power_w,
            single_power_w=data.single_power_w,
            references=[(ref.label, ref.rate_bps, ref.distance_m) for ref in data.references],
            title=title,
        )
    )


_RATE_COLUMNS = (
    Column("distance (km)", "distance_m", 1e-3, ".1f"),
    Column("elevation (deg)", "elevation_deg", 1.0, ".3f"),
    Column("P_LoS", "los_probability", 1.0, ".4f"),
    Column("gain CB", "gain_cb", 1.0, ".3f"),
    Column("rate CB (bit/s)", "rate_bps_cb", 1.0, ".4e"),
    Column("rate single (bit/s)", "rate_bps_single", 1.0, ".4e"),
)


def _rate_distance_table(result: RateDistanceResult) -> str:
    data = result.curve
    lines = [
        f"Rate vs BS distance: N = {data.num_uavs}, P_t = {data.total_power_w:g} W, "
        f"altitude {data.altitude_m:g} m, B = {data.bandwidth_hz / 1e6:g} MHz",
        format_table(result.table.rows, _RATE_COLUMNS),
    ]
    lines += [
        f"paper Table III LAA {ref.label}: {ref.rate_bps:.4g} bit/s at "
        f"{ref.distance_m / 1e3:.3f} km"
        for ref in data.references
    ]
    return "\n".join(lines)


_RATE_FULL = RateDistanceConfig()


class RateDistanceFigure(Study[RateDistanceConfig, RateDistanceResult]):
    """The rate-distance figure (module docstring)."""

    def compute(
        self, config: RateDistanceConfig, runs: TrainedRuns, context: StudyContext
    ) -> RateDistanceResult:
        return _run_rate_distance(config, context)

    def write(self, result: RateDistanceResult, out_dir: Path) -> list[Path]:
        return _write_rate_distance(result, out_dir)

    def table(self, result: RateDistanceResult) -> str:
        return _rate_distance_table(result)


RATE_DISTANCE = RateDistanceFigure(
    name="rate-distance",
    description="paper Fig. 3: rate of a 16-UAV CB array and of one UAV vs BS distance",
    presets={
        "tiny": RateDistanceConfig(distances_m=DEFAULT_DISTANCES_M[::20]),
        "quick": _RATE_FULL,
        "paper": _RATE_FULL,
    },
)
"""Paper Fig. 3."""


@dataclass(frozen=True, kw_only=True)
class EnergySpeedConfig:
    """Fig. 2: the speed grids of the figure and of the printed table."""

    speeds_mps: tuple[float, ...] = DEFAULT_SPEEDS_MPS
    """Speeds of the figure [m/s] (V_me and V_mr are added)."""
    table_speeds_mps: tuple[float, ...] = TABLE_SPEEDS_MPS
    """Speeds of the printed table [m/s] (V_me and V_mr are added)."""


@dataclass(frozen=True, kw_only=True)
class EnergySpeedResult:
    """The figure's curves and the printed table's rows."""

    curve: PowerSpeed
    table: PowerSpeed


def _run_energy_speed(config: EnergySpeedConfig, context: StudyContext) -> EnergySpeedResult:
    scenario = Scenario()
    return EnergySpeedResult(
        curve=power_vs_speed(scenario, config.speeds_mps),
        table=power_vs_speed(scenario, config.table_speeds_mps),
    )


def _write_energy_speed(result: EnergySpeedResult, out_dir: Path) -> list[Path]:
    data = result.curve
    return list(
        plot_power_speed(
            data.rows,
            out_dir / "energy_speed.png",
            v_me_mps=data.v_me_mps,
            v_mr_mps=data.v_mr_mps,
            title=f"Rotary-wing UAV, m = {data.mass_kg:g} kg (Zeng 2019 rotor)",
        )
    )


_POWER_COLUMNS = (
    Column("speed (m/s)", "speed_mps", 1.0, ".2f"),
    Column("", "mark"),
    Column("horizontal (W)", "power_w_horizontal", 1.0, ".2f"),
    Column("climb heur. (W)", "power_w_climb_heuristic", 1.0, ".2f"),
    Column("descent heur. (W)", "power_w_descent_heuristic", 1.0, ".2f"),
    Column("climb mom. (W)", "power_w_climb_momentum", 1.0, ".2f"),
    Column("descent mom. (W)", "power_w_descent_momentum", 1.0, ".2f"),
)


def _energy_speed_table(result: EnergySpeedResult) -> str:
    data = result.curve
    return (
        f"Propulsion power vs speed: V_me = {data.v_me_mps:.4f} m/s, "
        f"V_mr = {data.v_mr_mps:.4f} m/s\n" + format_table(result.table.rows, _POWER_COLUMNS)
    )


_SPEED_FULL = EnergySpeedConfig()


class EnergySpeedFigure(Study[EnergySpeedConfig, EnergySpeedResult]):
    """The energy-speed figure (module docstring)."""

    def compute(
        self, config: EnergySpeedConfig, runs: TrainedRuns, context: StudyContext
    ) -> EnergySpeedResult:
        return _run_energy_speed(config, context)

    def write(self, result: EnergySpeedResult, out_dir: Path) -> list[Path]:
        return _write_energy_speed(result, out_dir)

    def table(self, result: EnergySpeedResult) -> str:
        return _energy_speed_table(result)


ENERGY_SPEED = EnergySpeedFigure(
    name="energy-speed",
    description="paper Fig. 2: horizontal / climb / descent propulsion power vs speed",
    presets={
        "tiny": EnergySpeedConfig(speeds_mps=DEFAULT_SPEEDS_MPS[::30]),
        "quick": _SPEED_FULL,
        "paper": _SPEED_FULL,
    },
)
"""Paper Fig. 2."""
