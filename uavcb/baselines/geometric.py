"""Geometric formations of the paper's LAA and RAA baselines (Sec. 5.1).

A formation is a set of N hover slots centred on the flight box's vertical axis at one altitude,
uniformly excited (I = 1) and symmetric about the array origin: a line along x (LAA) or the most
square grid in the x-y plane (RAA: 4 x 4 for N = 16), with spacing d_min by default.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from uavcb.physics.energy import flight_energy
from uavcb.scenario import Scenario

__all__ = [
    "FORMATIONS",
    "assign_slots",
    "check_formations",
    "grid_shape",
    "linear_formation",
    "rectangular_formation",
]


def grid_shape(num_uavs: int) -> tuple[int, int]:
    """The most square (rows, columns) grid with rows x columns = N and rows <= columns."""
    rows = max(r for r in range(1, math.isqrt(num_uavs) + 1) if num_uavs % r == 0)
    return rows, num_uavs // rows


def _checked(
    scenario: Scenario, spacing_m: float | None, altitude_m: float | None, extent_m: float
) -> tuple[float, float]:
    spacing = scenario.d_min_m if spacing_m is None else spacing_m
    altitude = (scenario.h_min_m + scenario.h_max_m) / 2 if altitude_m is None else altitude_m
    if not spacing >= scenario.d_min_m:
        raise ValueError(f"spacing_m must be >= d_min_m ({scenario.d_min_m}), got {spacing}")
    if not scenario.h_min_m <= altitude <= scenario.h_max_m:
        raise ValueError(
            f"altitude_m must lie in [{scenario.h_min_m}, {scenario.h_max_m}], got {altitude}"
        )
    if extent_m * spacing > scenario.area_length_m:
        raise ValueError(
            f"spacing_m={spacing} makes the formation wider than the area "
            f"({scenario.area_length_m} m)"
        )
    return spacing, altitude


def linear_formation(
    scenario: Scenario,
    spacing_m: float | None = None,
    altitude_m: float | None = None,
    dtype: torch.dtype = torch.float64,
) -> Tensor:
    """``[N, 3]`` slots of a linear array along x, centred at (0, 0, altitude) [m].

    Args:
        spacing_m: element spacing; default d_min.
        altitude_m: array altitude; default (H_min + H_max) / 2.
    """
    n = scenario.num_uavs
    spacing, altitude = _checked(scenario, spacing_m, altitude_m, n - 1)
    x = (torch.arange(n, dtype=dtype) - (n - 1) / 2) * spacing
    return torch.stack((x, torch.zeros_like(x), torch.full_like(x, altitude)), dim=-1)


def rectangular_formation(
    scenario: Scenario,
    spacing_m: float | None = None,
    altitude_m: float | None = None,
    dtype: torch.dtype = torch.float64,
) -> Tensor:
    """``[N, 3]`` slots of the most square planar grid (:func:`grid_shape`), centred [m]."""
    rows, columns = grid_shape(scenario.num_uavs)
    spacing, altitude = _checked(scenario, spacing_m, altitude_m, columns - 1)
    x = (torch.arange(columns, dtype=dtype) - (columns - 1) / 2) * spacing
    y = (torch.arange(rows, dtype=dtype) - (rows - 1) / 2) * spacing
    grid_y, grid_x = torch.meshgrid(y, x, indexing="ij")
    flat_x, flat_y = grid_x.reshape(-1), grid_y.reshape(-1)
    return torch.stack((flat_x, flat_y, torch.full_like(flat_x, altitude)), dim=-1)


def assign_slots(start: Tensor, slots: Tensor, **flight: Any) -> Tensor:
    """Slots reordered so that UAV i flies to ``result[i]`` at minimum total flight energy.

    The Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) on the N x N matrix of
    flight energies (paper Eq. 9) from every start to every slot.

    Args:
        start: ``[N, 3]`` current positions [m].
        slots: ``[N, 3]`` formation slots [m].
        **flight: keyword arguments of :func:`uavcb.physics.flight_energy`.

    Returns:
        ``[N, 3]`` assigned slots, in UAV order.
    """
    cost = flight_energy(start.unsqueeze(1), slots.unsqueeze(0), **flight).energy_j  # [N, N]
    rows, columns = linear_sum_assignment(cost.detach().cpu().numpy())
    order = torch.as_tensor(columns[rows.argsort()], device=slots.device)
    return slots[order]


FORMATIONS = {"laa": linear_formation, "raa": rectangular_formation}
"""Geometric formations by baseline name."""


def check_formations(config: object, name: str) -> None:
    """``config.name`` is a sequence of names of :data:`FORMATIONS` (``laa``, ``raa``)."""
    unknown = [value for value in getattr(config, name) if value not in FORMATIONS]
    if unknown:
        raise ValueError(f"{name} must name formations of {sorted(FORMATIONS)}, got {unknown}")
