"""Hover position errors of the UVAA (beyond the paper): the expected gain in closed form.

Every UAV hovers at its commanded position plus an i.i.d. Gaussian error
``delta_n ~ N(0, sigma^2 I_3)`` (GNSS hovering ~1-2 m, RTK ~2-5 cm). The gain toward the BS
direction ``u_0`` is ``G = eta |AF(u_0)|^2 / (I^T S I)`` (:func:`uavcb.physics.directivity`), and
how much of it survives depends on how the phases are synchronised (docs/assumptions.md):

* ``open`` loop — the phases ``Psi`` are steered from the *nominal* positions, so each element
  adds the phase error ``k u_0 . delta_n``, Gaussian with variance ``k^2 sigma^2``:
  ``E exp(j k u_0 . delta) = rho = exp(-k^2 sigma^2 / 2)`` and, as for von Mises phase errors
  (paper Eq. 24-25),

      E|AF(u_0)|^2 = sum I^2 + rho^2 ((sum I)^2 - sum I^2).

  The phases stay fixed while the separations move, ``d_mn -> d_mn + Delta`` with
  ``Delta = delta_m - delta_n ~ N(0, 2 sigma^2 I_3)``, and since
  ``sinc(k |r|) = (1 / 4 pi) int exp(j k u . r) dOmega``,
  ``E sinc(k |d + Delta|) = exp(-k^2 sigma^2) sinc(k d)`` exactly, so

      E[I^T S I] = sum I^2 + exp(-k^2 sigma^2) (I^T S_0 I - sum I^2).

* ``closed`` loop — the phases are re-aligned at the BS from the true positions (e.g. one-bit
  feedback), so the peak stays ``(sum I)^2``; the radiated power moves with the true
  positions, ``S_mn = cos(k u_0 . D) sinc(k |D|)`` with ``D = d + Delta``. Averaging the plane
  waves over ``Delta`` gives, with ``w = 2 k^2 sigma^2 + j k u_0 . d``, ``d_perp`` the part of
  ``d`` orthogonal to ``u_0`` and ``q = sqrt(w^2 - k^2 |d_perp|^2)``, ::

      E[cos(k u_0 . D) sinc(k |D|)] = Re[exp(-w) sinh(q) / q],

  which is ``cos(k u_0 . d) sinc(k d)`` at ``sigma = 0`` (:func:`closed_loop_coupling`).

The expected gain is the ratio of the two exact expectations (as
:func:`uavcb.physics.sync.expected_gain`); it equals ``E[G]`` to second order in the
fluctuation of ``I^T S I``. At 2.4 GHz (``lambda`` = 12.5 cm) ``sigma`` = 1 cm is a 29 deg
phase error (``rho^2 = 0.78``).
"""

from __future__ import annotations

import math
from typing import Literal

import torch
from torch import Tensor

from uavcb.physics.array import array_power_integral, steering_phases, unit_vector
from uavcb.physics.sync import gain_of_powers, partially_coherent

__all__ = [
    "SYNC_LOOPS",
    "SyncLoop",
    "position_coherence",
    "closed_loop_coupling",
    "expected_peak_power_position",
    "expected_power_integral_position",
    "expected_gain_position",
]

SyncLoop = Literal["open", "closed"]
"""How the phases are synchronised under position errors (module docstring)."""
SYNC_LOOPS: tuple[str, ...] = ("open", "closed")


def _check_loop(sync: str) -> None:
    if sync not in SYNC_LOOPS:
        raise ValueError(f"sync must be one of {SYNC_LOOPS}, got {sync!r}")


def position_coherence(std_m: float, wavelength: float) -> float:
    """``rho = E exp(j k u . delta) = exp(-k^2 sigma^2 / 2)`` for ``delta ~ N(0, sigma^2 I_3)``
    and any unit vector ``u`` (``k = 2 pi / lambda``).

    Args:
        std_m: per-axis standard deviation ``sigma`` of the hover error [m].
        wavelength: carrier wavelength [m].
    """
    k = 2.0 * math.pi / wavelength
    return math.exp(-0.5 * (k * std_m) ** 2)


def closed_loop_coupling(
    separation: Tensor, direction: Tensor, std_m: float, wavelength: float
) -> Tensor:
    """``E[cos(k u_0 . D) sinc(k |D|)]`` for ``D = d + Delta``, ``Delta ~ N(0, 2 sigma^2 I_3)``.

    The closed form of the module docstring, ``Re[exp(-w) sinh(q) / q]``, evaluated stably:
    ``sinh(q) / q`` is even in ``q``, the sign of ``q`` is chosen with ``Re(q conj(w)) >= 0`` so
    that ``q + w`` stays away from 0, and ``exp(q - w) = exp(-k^2 |d_perp|^2 / (q + w))``
    (both exponents have non-positive real parts, so nothing overflows at large ``sigma``).

    Args:
        separation: ``[..., 3]`` nominal separation vectors ``d`` [m].
        direction: ``[..., 3]`` unit vector ``u_0`` toward the BS (broadcastable).
        std_m: per-axis standard deviation ``sigma`` of each UAV's hover error [m].
        wavelength: carrier wavelength [m].

    Returns:
        ``[...]`` expected coupling (real, the dtype of ``separation``).
    """
    k = 2.0 * math.pi / wavelength
    along = (separation * direction).sum(dim=-1)
    across_sq = (separation.square().sum(dim=-1) - along.square()).clamp_min(0.0)
    w = torch.complex(torch.full_like(along, 2.0 * (k * std_m) ** 2), k * along)
    q = torch.sqrt(w.square() - k**2 * across_sq)
    q = torch.where((q * w.conj()).real >= 0, q, -q)
    total = q + w
    small = q.abs() < 1e-6
    safe_q = torch.where(small, torch.ones_like(q), q)
    safe_total = torch.where(total.abs() > 0, total, torch.ones_like(total))
    ratio = (torch.exp(-(k**2) * across_sq / safe_total) - torch.exp(-total)) / (2.0 * safe_q)
    series = torch.exp(-w) * (1.0 + q.square() / 6.0)  # sinh(q) / q near q = 0
    return torch.where(small, series, ratio).real


def expected_peak_power_position(
    weights: Tensor, std_m: float, wavelength: float, sync: SyncLoop = "open"
) -> Tensor:
    """``E|AF(u_0)|^2`` under hover errors: ``sum I^2 + rho^2 ((sum I)^2 - sum I^2)`` with
    ``rho`` = :func:`position_coherence` (open loop), ``(sum I)^2`` (closed loop).

    Args:
        weights: ``[..., N]`` excitation current weights.
        std_m: per-axis standard deviation ``sigma`` of the hover error [m].
        wavelength: carrier wavelength [m].
        sync: ``open`` or ``closed``.

    Returns:
        ``[...]`` expected power toward the BS.
    """
    _check_loop(sync)
    coherent = weights.sum(dim=-1).square()
    if sync == "closed":
        return coherent
    factor = torch.tensor(position_coherence(std_m, wavelength) ** 2, dtype=weights.dtype)
    return partially_coherent(coherent, weights.square().sum(dim=-1), factor)


def expected_power_integral_position(
    positions: Tensor,
    weights: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    std_m: float,
    sync: SyncLoop = "open",
) -> Tensor:
    """``E[I^T S I]`` of an array steered to (theta, phi) from ``positions`` under hover errors.

    Open loop: ``sum I^2 + exp(-k^2 sigma^2) (I^T S_0 I - sum I^2)``; closed loop:
    ``sum I^2 + sum_{m != n} I_m I_n`` :func:`closed_loop_coupling` ``(r_m - r_n)``.

    Args:
        positions: ``[..., N, 3]`` nominal element positions [m].
        weights: ``[..., N]`` excitation current weights.
        theta: ``[...]`` polar angle of the BS direction [rad].
        phi: ``[...]`` azimuth of the BS direction [rad].
        wavelength: carrier wavelength [m].
        std_m: per-axis standard deviation ``sigma`` of the hover error [m].
        sync: ``open`` or ``closed``.

    Returns:
        ``[...]`` expected average radiation intensity ``E[U_0]``.
    """
    _check_loop(sync)
    incoherent = weights.square().sum(dim=-1)
    if sync == "open":
        phases = steering_phases(positions, theta, phi, wavelength)
        nominal = array_power_integral(positions, weights, phases, wavelength)
        factor = torch.tensor(position_coherence(std_m, wavelength) ** 2, dtype=weights.dtype)
        return partially_coherent(nominal, incoherent, factor)
    separation = positions.unsqueeze(-2) - positions.unsqueeze(-3)  # [..., N, N, 3]
    direction = unit_vector(theta, phi)[..., None, None, :]
    coupling = closed_loop_coupling(separation, direction, std_m, wavelength)
    eye = torch.eye(weights.shape[-1], dtype=torch.bool, device=weights.device)
    coupling = torch.where(eye, torch.ones_like(coupling), coupling)
    return torch.einsum("...m,...mn,...n->...", weights, coupling, weights)


def expected_gain_position(
    positions: Tensor,
    weights: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    std_m: float,
    sync: SyncLoop = "open",
    efficiency: float = 1.0,
) -> Tensor:
    """Array gain toward (theta, phi) under hover errors, in closed form:
    ``eta E|AF(u_0)|^2 / E[I^T S I]`` (:func:`expected_peak_power_position` over
    :func:`expected_power_integral_position`); :func:`uavcb.physics.array_gain` at ``sigma = 0``.

    Args:
        positions: ``[..., N, 3]`` nominal element positions [m].
        weights: ``[..., N]`` excitation current weights.
        theta: ``[...]`` polar angle of the BS direction [rad].
        phi: ``[...]`` azimuth of the BS direction [rad].
        wavelength: carrier wavelength [m].
        std_m: per-axis standard deviation ``sigma`` of the hover error [m].
        sync: ``open`` or ``closed``.
        efficiency: antenna array efficiency ``eta``.

    Returns:
        ``[...]`` linear gain; 0 where every weight is 0.
    """
    peak = expected_peak_power_position(weights, std_m, wavelength, sync)
    average = expected_power_integral_position(
        positions, weights, theta, phi, wavelength, std_m, sync
    )
    return gain_of_powers(peak, average, efficiency)
