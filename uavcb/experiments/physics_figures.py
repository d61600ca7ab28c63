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

import numpy as np
import torch
from scipy.optimize import brentq
from torch import Tensor

from uavcb.baselines.calibration import PAPER_LAA_RATES_BPS
from uavcb.baselines.geometric import linear_formation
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
from uavcb.scenario import Scenario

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
