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
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from uavcb.baselines.calibration import PAPER_LAA_RATES_BPS
from uavcb.baselines.geometric import linear_formation
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.physics.energy import PowerSpeed, power_vs_speed
from uavcb.physics.link_budget import RateDistance, distance_at_rate, rate_vs_distance
from uavcb.plotting.physics import plot_power_speed, plot_rate_distance
from uavcb.scenario import ChannelParams, Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_positive

__all__ = [
    "DEFAULT_DISTANCES_M",
    "DEFAULT_SPEEDS_MPS",
    "MISSION_AZIMUTH_RAD",
    "TABLE_DISTANCES_M",
    "TABLE_SPEEDS_MPS",
    "PowerCurve",
    "RateCurve",
    "ReferencePoint",
]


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
class RateCurve:
    """Fig. 3's rows: rate of the LAA as a CB array and of a single UAV versus BS distance."""

    rows: list[Row]
    """The fields of :class:`~uavcb.physics.link_budget.RateDistance` as columns, one row per
    distance."""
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
class PowerCurve:
    """Fig. 2's rows: propulsion power versus speed, horizontal and vertical."""

    rows: list[Row]
    """The power fields of :class:`~uavcb.physics.energy.PowerSpeed` as columns, one row per
    speed, and ``mark`` (``"V_me"``, ``"V_mr"`` or empty)."""
    v_me_mps: float
    """Maximum-endurance speed argmin P(v) [m/s]."""
    v_mr_mps: float
    """Maximum-range speed argmin P(v) / v [m/s]."""
    mass_kg: float
    """UAV mass used by the vertical models [kg]."""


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


def _columns(result: RateDistance | PowerSpeed) -> list[Row]:
    """The tensor fields of ``result`` as rows (field name -> value), one per entry."""
    values = {
        field.name: getattr(result, field.name).tolist()
        for field in fields(result)
        if isinstance(getattr(result, field.name), Tensor)
    }
    return [dict(zip(values, row, strict=True)) for row in zip(*values.values(), strict=True)]


def _rate_curve(scenario: Scenario, distances_m: Sequence[float]) -> RateCurve:
    """Fig. 3 of the LAA baseline (:func:`~uavcb.baselines.geometric.linear_formation`).

    ``scenario.num_uavs`` UAVs on a line along x, spaced d_min, centred above the area centre at
    the middle of [H_min, H_max], uniformly excited (I_i = 1), the BS on the ground in azimuth
    :data:`MISSION_AZIMUTH_RAD` (:func:`uavcb.physics.link_budget.rate_vs_distance`). At
    d_min = 0.5 m (~4.003 lambda at 2.4 GHz) the elements are almost uncoupled and the gain is
    N to within 1 % in every direction (16.01 at that azimuth, 15.84 broadside, for N = 16).
    The paper's Table III LAA rates are located on the curve (:attr:`RateCurve.references`).
    """
    grid = _positive_grid(distances_m, "distances_m", allow_zero=False)
    positions = linear_formation(scenario, dtype=_DTYPE)
    channel = scenario.channel
    link = {
        "azimuth_rad": MISSION_AZIMUTH_RAD,
        "total_power_w": scenario.total_tx_power_w,
        "single_power_w": channel.tx_power_per_uav_w,
        "efficiency": channel.efficiency,
        **channel.rate_kwargs(),
    }
    references = tuple(
        ReferencePoint(
            label=label, rate_bps=rate, distance_m=distance_at_rate(rate, positions, **link)
        )
        for label, rate in zip(("BS 1 (far)", "BS 2 (near)"), PAPER_LAA_RATES_BPS, strict=True)
    )
    return RateCurve(
        rows=_columns(rate_vs_distance(positions, grid, **link)),
        num_uavs=scenario.num_uavs,
        altitude_m=float(positions[0, 2]),
        spacing_m=float(positions[1, 0] - positions[0, 0]),
        total_power_w=scenario.total_tx_power_w,
        single_power_w=channel.tx_power_per_uav_w,
        bandwidth_hz=channel.bandwidth_hz,
        references=references,
    )


def _power_curve(scenario: Scenario, speeds_mps: Sequence[float]) -> PowerCurve:
    """Fig. 2 of ``scenario.uav`` (:func:`uavcb.physics.energy.power_vs_speed`), V_me and V_mr
    marked."""
    grid = _positive_grid(speeds_mps, "speeds_mps", allow_zero=True)
    mass = scenario.uav.mass_kg
    power = power_vs_speed(grid, mass, **scenario.uav.rotor.as_kwargs())
    marks = {power.v_me_mps: "V_me", power.v_mr_mps: "V_mr"}
    rows = [{**row, "mark": marks.get(float(row["speed_mps"]), "")} for row in _columns(power)]
    return PowerCurve(rows=rows, v_me_mps=power.v_me_mps, v_mr_mps=power.v_mr_mps, mass_kg=mass)


# ----------------------------------------------------------------------------- the studies


@dataclass(frozen=True, kw_only=True)
class RateDistanceConfig:
    """Fig. 3: the distance grid and the bandwidth the paper leaves open."""

    bandwidth_hz: float = ChannelParams().bandwidth_hz
    """Transmission bandwidth B [Hz] (the paper gives none; docs/assumptions.md)."""
    distances_m: tuple[float, ...] = DEFAULT_DISTANCES_M
    """Horizontal BS distances of the figure [m]."""
    table_distances_m: tuple[float, ...] = TABLE_DISTANCES_M
    """Distances of the printed table [m]."""

    def __post_init__(self) -> None:
        check_positive(self, "bandwidth_hz")


@dataclass(frozen=True, kw_only=True)
class RateDistanceResult:
    """The figure's curve, the printed table's rows and the scenario they used."""

    curve: RateCurve
    table: RateCurve
    scenario: Scenario


_RATE_COLUMNS = (
    Column("distance (km)", "distance_m", 1e-3, ".1f"),
    Column("elevation (deg)", "elevation_deg", 1.0, ".3f"),
    Column("P_LoS", "los_probability", 1.0, ".4f"),
    Column("gain CB", "gain_cb", 1.0, ".3f"),
    Column("rate CB (bit/s)", "rate_bps_cb", 1.0, ".4e"),
    Column("rate single (bit/s)", "rate_bps_single", 1.0, ".4e"),
)


_RATE_FULL = RateDistanceConfig()


class RateDistanceFigure(Study[RateDistanceConfig, RateDistanceResult]):
    """The rate-distance figure (module docstring)."""

    def compute(
        self, config: RateDistanceConfig, runs: TrainedRuns, context: StudyContext
    ) -> RateDistanceResult:
        scenario = Scenario(channel=ChannelParams(bandwidth_hz=config.bandwidth_hz))
        return RateDistanceResult(
            curve=_rate_curve(scenario, config.distances_m),
            table=_rate_curve(scenario, config.table_distances_m),
            scenario=scenario,
        )

    def write(self, result: RateDistanceResult, out_dir: Path) -> list[Path]:
        data, channel = result.curve, result.scenario.channel
        title = (
            f"N = {data.num_uavs} UAVs at {data.altitude_m:g} m, B = "
            f"{data.bandwidth_hz / 1e6:g} MHz, "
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

    def table(self, result: RateDistanceResult) -> str:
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

    curve: PowerCurve
    table: PowerCurve


_POWER_COLUMNS = (
    Column("speed (m/s)", "speed_mps", 1.0, ".2f"),
    Column("", "mark"),
    Column("horizontal (W)", "power_w_horizontal", 1.0, ".2f"),
    Column("climb heur. (W)", "power_w_climb_heuristic", 1.0, ".2f"),
    Column("descent heur. (W)", "power_w_descent_heuristic", 1.0, ".2f"),
    Column("climb mom. (W)", "power_w_climb_momentum", 1.0, ".2f"),
    Column("descent mom. (W)", "power_w_descent_momentum", 1.0, ".2f"),
)


_SPEED_FULL = EnergySpeedConfig()


class EnergySpeedFigure(Study[EnergySpeedConfig, EnergySpeedResult]):
    """The energy-speed figure (module docstring)."""

    def compute(
        self, config: EnergySpeedConfig, runs: TrainedRuns, context: StudyContext
    ) -> EnergySpeedResult:
        scenario = Scenario()
        return EnergySpeedResult(
            curve=_power_curve(scenario, config.speeds_mps),
            table=_power_curve(scenario, config.table_speeds_mps),
        )

    def write(self, result: EnergySpeedResult, out_dir: Path) -> list[Path]:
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

    def table(self, result: EnergySpeedResult) -> str:
        data = result.curve
        return (
            f"Propulsion power vs speed: V_me = {data.v_me_mps:.4f} m/s, "
            f"V_mr = {data.v_mr_mps:.4f} m/s\n" + format_table(result.table.rows, _POWER_COLUMNS)
        )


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
