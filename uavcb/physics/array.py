"""Virtual antenna array of the UAV swarm: array factor, phase compensation and gain.

Conventions (see ``docs/assumptions.md``):

* positions are Cartesian metres, ``[..., N, 3]``; weights are excitation current weights
  ``I_i`` in ``[0, 1]``, ``[..., N]``;
* a direction is (theta, phi) in radians: polar angle theta from +z, azimuth phi from +x;
* elements are isotropic (``w(theta, phi) = 1``, paper Sec. 3.1).

The array gain (paper Eq. 4, ``eq:array_gain``) is computed in closed form. With isotropic
elements and phases ``Psi``, the radiated power integral is ::

    integral |AF|^2 dOmega = 4 pi sum_m sum_n I_m I_n cos(Psi_m - Psi_n) sinc(k d_mn),

with ``sinc(x) = sin(x) / x`` and ``d_mn`` the distance between elements m and n, so that the
directivity is ``D = |AF(u0)|^2 / (I^T S I)`` with ``S_mn = cos(Psi_m - Psi_n) sinc(k d_mn)``
(Costa & Abrao, arXiv:1810.01487). This is exact and costs O(N^2) per task, where a quadrature
accurate to 1e-3 over a 100 m array needs ~1e7 directions.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "pairwise_distances",
    "unit_vector",
    "direction_to",
    "steering_phases",
    "array_factor",
    "array_power_integral",
    "directivity",
    "array_gain",
    "directivity_quadrature",
]


_BLOCK_ELEMENTS = 1 << 16
"""Elements of one ``[rows, N, N]`` block of pairwise work (256 KiB of float32): a block's
temporaries stay in the L2 cache and come from the allocator's reused small blocks, where whole
``[B, N, N]`` temporaries at B = 4096 would stream through memory and fault in fresh pages."""


def _row_blocks(rows: int, row_elements: int) -> Iterator[slice]:
    """Consecutive slices of ``rows`` rows, each of about ``_BLOCK_ELEMENTS`` elements (one
    empty slice when ``rows = 0``)."""
    step = max(1, _BLOCK_ELEMENTS // max(row_elements, 1))
    return (slice(start, start + step) for start in range(0, max(rows, 1), step))


def _squared_distances(positions: Tensor) -> Tensor:
    """``[..., N, N]`` squared distances from coordinate differences, coordinate-major."""
    x, y, z = (c.contiguous() for c in positions.unbind(dim=-1))  # each [..., N]
    dx = x.unsqueeze(-1) - x.unsqueeze(-2)
    dy = y.unsqueeze(-1) - y.unsqueeze(-2)
    dz = z.unsqueeze(-1) - z.unsqueeze(-2)
    return dx.square_().addcmul_(dy, dy).addcmul_(dz, dz)


def pairwise_distances(positions: Tensor) -> Tensor:
    """Exact distances between every pair of points.

    Computed from coordinate differences (``torch.cdist``'s matrix-product shortcut loses ~1e-7
    relative accuracy), coordinate-major, in cache-sized blocks of the batch.

    Args:
        positions: ``[..., N, 3]`` positions [m].

    Returns:
        ``[..., N, N]`` distances [m], zero on the diagonal.
    """
    if positions.requires_grad and torch.is_grad_enabled():
        # Differentiable everywhere: sqrt'(0) is infinite, so coincident points (the diagonal)
        # take a zero-gradient branch.
        squared = _squared_distances(positions)
        apart = squared > 0
        return torch.where(apart, torch.where(apart, squared, 1.0).sqrt(), 0.0)
    n = positions.shape[-2]
    flat = positions.reshape(-1, n, 3)
    distances = flat.new_empty(flat.shape[0], n, n)
    for rows in _row_blocks(flat.shape[0], n * n):
        torch.sqrt(_squared_distances(flat[rows]), out=distances[rows])
    return distances.reshape(*positions.shape[:-2], n, n)


def unit_vector(theta: Tensor, phi: Tensor) -> Tensor:
    """Unit vector of direction (theta, phi).

    Args:
        theta: polar angle from +z [rad], any shape ``[...]``.
        phi: azimuth from +x [rad], broadcastable with ``theta``.

    Returns:
        ``[..., 3]`` unit vectors ``(sin t cos p, sin t sin p, cos t)``.
    """
    sin_theta = torch.sin(theta)
    return torch.stack(
        (sin_theta * torch.cos(phi), sin_theta * torch.sin(phi), torch.cos(theta)), dim=-1
    )


def direction_to(source: Tensor, target: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Spherical coordinates of ``target`` seen from ``source``.

    Args:
        source: ``[..., 3]`` positions [m].
        target: ``[..., 3]`` positions [m], broadcastable with ``source``.

    Returns:
        ``(theta, phi, distance)``, each ``[...]``: polar angle from +z [rad] in ``[0, pi]``,
        azimuth ``atan2(dy, dx)`` [rad] in ``(-pi, pi]`` (the paper's arcsin form loses the
        quadrant), and distance [m].
    """
    # Contiguous coordinate planes: norms over a last axis of 3, or strided planes, are slow on CPU.
    dx, dy, dz = torch.movedim(target - source, -1, 0).contiguous()
    horizontal = torch.hypot(dx, dy)
    return torch.atan2(horizontal, dz), torch.atan2(dy, dx), torch.hypot(horizontal, dz)


def steering_phases(positions: Tensor, theta: Tensor, phi: Tensor, wavelength: float) -> Tensor:
    """Initial phases that steer the main lobe toward (theta, phi) (paper Eq. 6).

    ``Psi_i = -k u(theta, phi) . (r_i - r_o)`` with ``k = 2 pi / lambda`` and ``r_o`` the centroid
    of the positions (the UVAA origin). Relative to the origin, ``AF(theta, phi) = sum_i I_i``
    exactly; the origin only adds a common phase, which changes no power quantity.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        theta: ``[...]`` polar angle of the steering direction [rad].
        phi: ``[...]`` azimuth of the steering direction [rad].
        wavelength: carrier wavelength [m].

    Returns:
        ``[..., N]`` phases [rad].
    """
    k = 2.0 * math.pi / wavelength
    centred = positions - positions.mean(dim=-2, keepdim=True)
    u = unit_vector(theta, phi).unsqueeze(-2)
    # u . (r_i - r_o) on contiguous coordinate planes: a sum over a last axis of 3 is slow on CPU
    x, y, z = torch.movedim(centred * u, -1, 0).contiguous()
    return (x + y + z).mul_(-k)


def array_factor(
    positions: Tensor,
    weights: Tensor,
    phases: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
) -> Tensor:
    """Array factor ``AF(theta, phi) = sum_i I_i exp(j Psi_i) exp(j k u . r_i)`` (paper Eq. 5).

    Positions are taken relative to their centroid (a common phase only).

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        phases: ``[..., N]`` initial phases ``Psi_i`` [rad].
        theta: ``[..., M]`` polar angles of the evaluation directions [rad].
        phi: ``[..., M]`` azimuths of the evaluation directions [rad].
        wavelength: carrier wavelength [m].

    Returns:
        ``[..., M]`` complex array factor.
    """
    k = 2.0 * math.pi / wavelength
    centred = positions - positions.mean(dim=-2, keepdim=True)
    u = unit_vector(theta, phi)  # [..., M, 3]
    path_phase = k * torch.einsum("...md,...nd->...mn", u, centred)  # [..., M, N]
    total_phase = path_phase + phases.unsqueeze(-2)
    real = (weights.unsqueeze(-2) * torch.cos(total_phase)).sum(dim=-1)
    imag = (weights.unsqueeze(-2) * torch.sin(total_phase)).sum(dim=-1)
    return torch.complex(real, imag)


def _sinc(x: Tensor) -> Tensor:
    """Unnormalised sinc ``sin(x) / x`` for ``x >= 0``, with ``sinc(0) = 1``.

    ``torch.sinc`` is the normalised ``sin(pi x) / (pi x)`` and ~4x slower on CPU; clamping at a
    tiny positive value gives exactly 1 at 0 (``sin(t) == t`` in floating point for tiny t).
    """
    x = x.clamp_min(1e-30)
    return torch.sin(x).div_(x)


def array_power_integral(
    positions: Tensor,
    weights: Tensor,
    phases: Tensor,
    wavelength: float,
    separation: Tensor | None = None,
) -> Tensor:
    """Closed-form ``(1 / 4 pi) integral |AF|^2 dOmega = I^T S I`` for isotropic elements.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        phases: ``[..., N]`` initial phases [rad].
        wavelength: carrier wavelength [m].
        separation: ``[..., N, N]`` :func:`pairwise_distances` of ``positions`` [m], if known.

    Returns:
        ``[...]`` average radiation intensity ``U_0`` (same units as ``|AF|^2``).
    """
    k = 2.0 * math.pi / wavelength
    if separation is None:
        separation = pairwise_distances(positions)
    n = weights.shape[-1]
    # cos(Psi_m - Psi_n) = cos Psi_m cos Psi_n + sin Psi_m sin Psi_n, so with
    # c = I cos Psi and s = I sin Psi:  I^T S I = c^T sinc(k d) c + s^T sinc(k d) s.
    in_phase = torch.stack((weights * torch.cos(phases), weights * torch.sin(phases)), dim=-1)
    batch = torch.broadcast_shapes(in_phase.shape[:-2], separation.shape[:-2])
    in_phase = in_phase.expand(*batch, n, 2).reshape(-1, n, 2)
    separation = separation.expand(*batch, n, n).reshape(-1, n, n)
    blocks = [  # sinc(k d) one cache-sized block of rows at a time
        (torch.matmul(_sinc(k * separation[rows]), in_phase[rows]) * in_phase[rows]).sum((-1, -2))
        for rows in _row_blocks(in_phase.shape[0], n * n)
    ]
    return torch.cat(blocks).reshape(batch)


def _intensity_ratio(intensity: Tensor, average: Tensor) -> Tensor:
    """``intensity / average``, 0 where nothing radiates (``average = 0``)."""
    radiates = average > 0
    return torch.where(radiates, intensity / torch.where(radiates, average, 1.0), 0.0)


def directivity(
    positions: Tensor,
    weights: Tensor,
    phases: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    separation: Tensor | None = None,
) -> Tensor:
    """Directivity toward (theta, phi) for arbitrary phases: ``|AF(u0)|^2 / (I^T S I)``.

    An array with no excitation (all weights zero) radiates nothing: its directivity is 0.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        phases: ``[..., N]`` initial phases [rad].
        theta: ``[...]`` polar angle of the direction [rad].
        phi: ``[...]`` azimuth of the direction [rad].
        wavelength: carrier wavelength [m].
        separation: ``[..., N, N]`` pairwise distances [m], if known.

    Returns:
        ``[...]`` linear directivity (dimensionless).
    """
    peak = array_factor(
        positions, weights, phases, theta.unsqueeze(-1), phi.unsqueeze(-1), wavelength
    ).squeeze(-1)
    intensity = peak.real.square() + peak.imag.square()
    average = array_power_integral(positions, weights, phases, wavelength, separation)
    return _intensity_ratio(intensity, average)


def array_gain(
    positions: Tensor,
    weights: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    efficiency: float = 1.0,
    separation: Tensor | None = None,
) -> Tensor:
    """Array gain toward (theta, phi) with phases compensated toward it (paper Eq. 4 and 6).

    ``G = eta (sum I)^2 / (I^T S I)``, ``S_mn = cos(Psi_m - Psi_n) sinc(k d_mn)``: with the
    phases compensated, ``|AF(u0)|^2 = (sum I)^2`` in closed form (no array factor is evaluated).

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights in ``[0, 1]``.
        theta: ``[...]`` polar angle of the target [rad].
        phi: ``[...]`` azimuth of the target [rad].
        wavelength: carrier wavelength [m].
        efficiency: antenna array efficiency ``eta`` in ``[0, 1]``.
        separation: ``[..., N, N]`` pairwise distances [m], if known (saves their computation).

    Returns:
        ``[...]`` linear gain; 0 where every weight is 0.
    """
    phases = steering_phases(positions, theta, phi, wavelength)
    average = array_power_integral(positions, weights, phases, wavelength, separation)
    return efficiency * _intensity_ratio(weights.sum(dim=-1).square(), average)


def directivity_quadrature(
    positions: Tensor,
    weights: Tensor,
    theta0: Tensor,
    phi0: Tensor,
    wavelength: float,
    n_theta: int,
    n_phi: int,
    phases: Tensor | None = None,
    max_directions_per_chunk: int = 1 << 16,
) -> Tensor:
    """Directivity by numerical quadrature of ``|AF|^2`` over the sphere (reference only).

    Gauss-Legendre nodes in ``cos(theta)`` (``n_theta``) times a uniform grid in phi (``n_phi``;
    the trapezoidal rule, spectrally accurate for periodic integrands). Directions are processed
    in chunks so that memory stays bounded for fine grids.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        theta0: ``[...]`` polar angle of the direction of interest [rad].
        phi0: ``[...]`` azimuth of the direction of interest [rad].
        wavelength: carrier wavelength [m].
        n_theta: number of Gauss-Legendre nodes in ``cos(theta)``.
        n_phi: number of azimuth samples.
        phases: ``[..., N]`` phases [rad]; default: steered toward (theta0, phi0).
        max_directions_per_chunk: directions evaluated per chunk (memory bound).

    Returns:
        ``[...]`` linear directivity.
    """
    if phases is None:
        phases = steering_phases(positions, theta0, phi0, wavelength)
    nodes, node_weights = np.polynomial.legendre.leggauss(n_theta)
    cos_theta = torch.as_tensor(nodes, dtype=positions.dtype, device=positions.device)
    w_theta = torch.as_tensor(node_weights, dtype=positions.dtype, device=positions.device)
    phi_grid = torch.arange(n_phi, dtype=positions.dtype, device=positions.device)
    phi_grid = phi_grid * (2.0 * math.pi / n_phi)
    batch_shape = weights.shape[:-1]
    rows_per_chunk = max(1, max_directions_per_chunk // n_phi)
    integral = torch.zeros(batch_shape, dtype=positions.dtype, device=positions.device)
    for start in range(0, n_theta, rows_per_chunk):
        rows = slice(start, start + rows_per_chunk)
        theta = torch.acos(cos_theta[rows]).unsqueeze(-1).expand(-1, n_phi).reshape(-1)
        phi = phi_grid.repeat(theta.numel() // n_phi)
        af = array_factor(
            positions,
            weights,
            phases,
            theta.expand(*batch_shape, -1),
            phi.expand(*batch_shape, -1),
            wavelength,
        )
        power = (af.real.square() + af.imag.square()).reshape(*batch_shape, -1, n_phi)
        integral = integral + (power.sum(dim=-1) * w_theta[rows]).sum(dim=-1)
    average = integral * (2.0 * math.pi / n_phi) / (4.0 * math.pi)
    peak = array_factor(
        positions, weights, phases, theta0.unsqueeze(-1), phi0.unsqueeze(-1), wavelength
    ).squeeze(-1)
    return (peak.real.square() + peak.imag.square()) / average
