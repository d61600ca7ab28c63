"""Candidate starts of the per-task references: staying, the geometric formations, clusters.

Every start is an action tensor in ``[0, 1]`` (``[..., N, 4]``, or flat ``[..., 4N]``, as
:class:`~uavcb.optimise.objective.BatchObjective` scores it) flying the UAVs to target
positions with uniform excitation I = 1: the start formation (every UAV stays where it is,
energy 0, feasible whenever the task's start respects d_min), the geometric formations (LAA,
RAA) with slots assigned by minimum flight energy, and the compact clusters of the global
search (:func:`cluster_actions`). :func:`spread_population` spreads a population around them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from uavcb.baselines.geometric import FORMATIONS, assign_slots
from uavcb.env.actions import ActionMap
from uavcb.env.core import Task
from uavcb.optimise.objective import DTYPE, Array
from uavcb.physics.array import array_gain, direction_to, pairwise_distances
from uavcb.scenario import Scenario

__all__ = [
    "CLUSTER_SHAPES",
    "cluster_actions",
    "directivity_shape",
    "seed_candidates",
    "spread_population",
    "start_actions",
]

CLUSTER_SHAPES = ("endfire", "broadside", "plane", "lattice", "directivity")
"""Compact cluster shapes of the global search's starts, in the frame of the BS direction:
``endfire`` (a line toward the BS), ``broadside`` (a horizontal line across it), ``plane``
(the most square vertical grid facing the BS), ``lattice`` (the most cubic 3-D grid) and
``directivity`` (the lattice moved by gradient ascent on the exact directivity toward the BS,
:func:`directivity_shape`)."""


def _uniform_actions(positions: torch.Tensor, scenario: Scenario) -> torch.Tensor:
    """``[..., N, 4]`` actions flying to ``positions [..., N, 3]`` [m] with weight I = 1."""
    positions = positions.to(DTYPE)
    return ActionMap(scenario).actions(positions, torch.ones_like(positions[..., 0]))


def start_actions(tasks: Task, scenario: Scenario) -> torch.Tensor:
    """``[T, N, 4]`` float64 actions keeping every UAV where it is, with weight I = 1.

    Flying nowhere costs no energy, so this is feasible whenever the start respects d_min.
    """
    return _uniform_actions(torch.as_tensor(tasks.start_positions), scenario)


def seed_candidates(tasks: Task, scenario: Scenario, formations: Sequence[str]) -> Array:
    """``[T, 1 + F, 4N]`` flat actions: the start formation, then each geometric formation.

    A formation's slots are assigned to the UAVs by minimum total flight energy
    (:func:`~uavcb.baselines.geometric.assign_slots`, as the LAA / RAA baselines), uniformly
    excited.

    Args:
        tasks: T tasks, start positions ``[T, N, 3]`` [m].
        scenario: the flight box, the UAVs' flight model and the formations' geometry.
        formations: F names of :data:`~uavcb.baselines.geometric.FORMATIONS` (``laa``, ``raa``).
    """
    starts = torch.as_tensor(tasks.start_positions, dtype=DTYPE)
    flight = scenario.uav.flight_kwargs()
    candidates = [start_actions(tasks, scenario)]
    for name in formations:
        slots = FORMATIONS[name](scenario, dtype=DTYPE)
        targets = torch.stack([assign_slots(start, slots, **flight) for start in starts])
        candidates.append(_uniform_actions(targets, scenario))
    return torch.stack(candidates, dim=1).flatten(start_dim=-2).cpu().numpy()


def spread_population(seeds: Array, size: int, sigma: float, rng: np.random.Generator) -> Array:
    """``[size, D]``: the seeds ``[S, D]``, then the first seed perturbed by Gaussian noise whose
    standard deviation [action units] grows linearly from ``sigma / (size - S)`` to ``sigma``
    over the other members, clipped to [0, 1] (only the first ``size`` rows if S > size)."""
    extra = max(size - seeds.shape[0], 0)
    scales = np.linspace(sigma / max(extra, 1), sigma, extra)[:, None]
    noise = scales * rng.standard_normal((extra, seeds.shape[1]))
    return np.concatenate((seeds, np.clip(seeds[0] + noise, 0.0, 1.0)))[:size]


def _shape_grid(num_uavs: int, dims: int) -> torch.Tensor:
    """``[N, 3]`` the first N points of the most cubic (dims = 3) or square (dims = 2, in the
    first two axes) integer grid, centred, unit pitch."""
    side = math.ceil(num_uavs ** (1.0 / dims) - 1e-9)
    axes = [torch.arange(side, dtype=DTYPE)] * dims + [torch.zeros(1, dtype=DTYPE)] * (3 - dims)
    points = torch.cartesian_prod(*axes)[:num_uavs]
    return points - points.mean(dim=0)


def _canonical_shape(shape: str, num_uavs: int) -> torch.Tensor:
    """``[N, 3]`` unit-pitch points in the BS frame (axis 0 toward the BS, 1 across, 2 up)."""
    line = torch.arange(num_uavs, dtype=DTYPE) - (num_uavs - 1) / 2
    zero = torch.zeros_like(line)
    if shape == "endfire":
        return torch.stack((line, zero, zero), dim=-1)
    if shape == "broadside":
        return torch.stack((zero, line, zero), dim=-1)
    if shape == "plane":
        return _shape_grid(num_uavs, 2)[:, [2, 0, 1]]  # (across, up) grid facing the BS
    return _shape_grid(num_uavs, 3)


def directivity_shape(
    slots: torch.Tensor,
    theta: torch.Tensor,
    phi: torch.Tensor,
    scenario: Scenario,
    steps: int,
    learning_rate_m: float = 0.01,
) -> torch.Tensor:
    """Slots moved by gradient ascent on the exact gain toward (theta, phi), then scaled so that
    every pair is at least d_min apart.

    Adam on ``-log G(x) + 10 sum_pairs relu(d_min (1 + 1e-3) - d_ij)^2 / d_min^2`` over the
    positions ``x`` (uniform weights; :func:`uavcb.physics.array_gain`): the negative
    ``cos(dPsi) sinc(k d)`` cross terms of ``I^T S I`` at spacings of a few wavelengths raise
    ``G / N`` above 1. The result is scaled about its centroid by
    ``max(1, d_min (1 + 1e-6) / min_ij d_ij)`` (scaling keeps the shape and makes C5 exact).

    Args:
        slots: ``[T, N, 3]`` initial positions [m].
        theta, phi: ``[T]`` BS direction [rad].
        scenario: wavelength and d_min.
        steps: Adam steps.
        learning_rate_m: Adam's step size [m].

    Returns:
        ``[T, N, 3]`` positions [m], every pair >= d_min apart.
    """
    d_min = scenario.d_min_m
    positions = slots.clone().requires_grad_(True)
    weights = torch.ones(slots.shape[:-1], dtype=slots.dtype)
    optimiser = torch.optim.Adam([positions], lr=learning_rate_m)
    upper = torch.triu(torch.ones(slots.shape[-2], slots.shape[-2], dtype=torch.bool), 1)
    for _ in range(steps):
        optimiser.zero_grad()
        gain = array_gain(positions, weights, theta, phi, scenario.channel.wavelength)
        distance = pairwise_distances(positions)[:, upper]
        crowding = torch.relu(d_min * (1 + 1e-3) - distance).square().sum(dim=-1) / d_min**2
        (10.0 * crowding - gain.log()).sum().backward()
        optimiser.step()
    with torch.no_grad():
        centre = positions.mean(dim=-2, keepdim=True)
        closest = pairwise_distances(positions)[:, upper].amin(dim=-1)
        scale = (d_min * (1 + 1e-6) / closest).clamp_min(1.0)[:, None, None]
        return centre + scale * (positions - centre)


def cluster_actions(
    tasks: Task,
    scenario: Scenario,
    *,
    shapes: Sequence[str],
    spacings_wavelengths: Sequence[float],
    centre_fractions: Sequence[float],
    gradient_steps: int,
) -> tuple[torch.Tensor, list[str]]:
    """``[T, C, N, 4]`` float64 actions of the compact clusters, and their C labels.

    Each cluster is a shape of :data:`CLUSTER_SHAPES` at a spacing (``s lambda``, at least
    d_min), turned to the BS azimuth seen from the start median, centred at the start median
    (x, y, z) moved ``fraction`` of the way toward the reference point, clipped to the box,
    uniformly excited, slots assigned by minimum flight energy (Hungarian, as LAA / RAA). The
    clusters run over shapes, then spacings, then centres: ``C = len(shapes) x
    len(spacings_wavelengths) x len(centre_fractions)``.

    Args:
        tasks: T tasks, start positions ``[T, N, 3]`` and BS positions ``[T, 3]`` [m].
        scenario: wavelength, d_min, the flight box and the flight model.
        shapes: names of :data:`CLUSTER_SHAPES`.
        spacings_wavelengths: element spacings [wavelengths] (raised to d_min where below it).
        centre_fractions: in [0, 1], how far each centre moves toward the reference point.
        gradient_steps: Adam steps of the ``directivity`` shape (:func:`directivity_shape`).
    """
    starts = torch.as_tensor(tasks.start_positions, dtype=DTYPE)
    bs = torch.as_tensor(tasks.bs_position, dtype=DTYPE)
    median = starts.median(dim=-2).values  # [T, 3]
    low, high = (torch.tensor(b, dtype=DTYPE) for b in (scenario.box_low, scenario.box_high))
    reference = torch.minimum(torch.maximum(bs, low), high)
    azimuth = torch.atan2(bs[:, 1] - median[:, 1], bs[:, 0] - median[:, 0])
    cos, sin = torch.cos(azimuth), torch.sin(azimuth)
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    rotation = torch.stack(  # [T, 3, 3]: BS frame -> world frame
        (
            torch.stack((cos, -sin, zero), -1),
            torch.stack((sin, cos, zero), -1),
            torch.stack((zero, zero, one), -1),
        ),
        dim=-2,
    )
    flight = scenario.uav.flight_kwargs()
    wavelength = scenario.channel.wavelength
    candidates, labels = [], []
    for shape in shapes:
        base = _canonical_shape("lattice" if shape == "directivity" else shape, scenario.num_uavs)
        for spacing_wl in spacings_wavelengths:
            spacing = max(spacing_wl * wavelength, scenario.d_min_m * (1 + 1e-6))
            local = torch.einsum("tij,nj->tni", rotation, base * spacing)
            if shape == "directivity":
                theta, phi, _ = direction_to(median, bs)
                local = directivity_shape(local, theta, phi, scenario, gradient_steps)
            for fraction in centre_fractions:
                centre = median + fraction * (reference - median)
                slots = (centre[:, None] + local - local.mean(dim=-2, keepdim=True)).clamp(
                    low, high
                )
                targets = torch.stack(
                    [assign_slots(s, t, **flight) for s, t in zip(starts, slots, strict=True)]
                )
                candidates.append(_uniform_actions(targets, scenario))
                labels.append(f"{shape} {spacing_wl:g} lambda, centre +{fraction:g}")
    return torch.stack(candidates, dim=1), labels
