"""Link budget of a CB array versus the BS distance (paper Fig. 3, ``fig:R``), float64.

The array (positions given, uniformly excited, I_i = 1) steers its phases toward the BS from its
centroid (paper Eq. 6); its gain is the exact closed form of
:func:`uavcb.physics.array.array_gain`. The BS lies on the ground at a horizontal distance from
the centroid's foot, in a given azimuth. The rate (Eq. 1-3) uses the slant distance from the
centroid and the elevation angle in degrees; the total power is N x the per-UAV power. Beside
it, a single UAV at the centroid with the per-UAV power and gain eta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from scipy.optimize import brentq
from torch import Tensor

from uavcb.physics.array import array_gain, direction_to
from uavcb.physics.channel import (
    elevation_angle_deg,
    los_probability,
    transmission_rate,
    wavelength,
)

__all__ = ["RateDistance", "distance_at_rate", "rate_vs_distance"]


@dataclass(frozen=True, kw_only=True)
class RateDistance:
    """Rate of a CB array and of a single UAV versus BS distance, ``[D]`` each."""

    distance_m: Tensor
    """Horizontal distance from the array centroid to the BS [m]."""
    slant_distance_m: Tensor
    """Distance from the centroid to the BS [m]."""
    elevation_deg: Tensor
    """Elevation angle of the link [deg]."""
    los_probability: Tensor
    """LoS probability (paper Eq. 1)."""
    gain_cb: Tensor
    """Array gain toward the BS (linear)."""
    rate_bps_cb: Tensor
    """Rate of the array [bit/s]."""
    rate_bps_single: Tensor
    """Rate of the single UAV [bit/s]."""


def rate_vs_distance(
    positions_m: Tensor,
    distances_m: Tensor,
    *,
    azimuth_rad: float,
    total_power_w: float,
    single_power_w: float,
    efficiency: float = 1.0,
    bandwidth: float,
    carrier_frequency: float = 2.4e9,
    noise_psd_dbm_hz: float = -157.0,
    path_loss_exponent: float = 2.0,
    mu_los_db: float = 3.0,
    mu_nlos_db: float = 23.0,
    C: float = 10.0,
    D: float = 0.6,
) -> RateDistance:
    """Rate of a uniformly excited CB array and of one UAV versus the horizontal BS distance.

    Args:
        positions_m: ``[N, 3]`` float64 UAV positions [m].
        distances_m: ``[D]`` float64 horizontal distances of the BS from the centroid [m], > 0.
        azimuth_rad: BS azimuth seen from the centroid [rad].
        total_power_w: total transmit power of the array P_t [W].
        single_power_w: transmit power of the single UAV [W].
        efficiency: antenna efficiency eta.
        bandwidth, carrier_frequency, noise_psd_dbm_hz, path_loss_exponent: the channel, as
            in :func:`uavcb.physics.channel.transmission_rate`.
        mu_los_db, mu_nlos_db, C, D: the LoS model, as there.

    Returns:
        :class:`RateDistance`, in the order of ``distances_m``.
    """
    rate = {
        "bandwidth": bandwidth,
        "carrier_frequency": carrier_frequency,
        "noise_psd_dbm_hz": noise_psd_dbm_hz,
        "path_loss_exponent": path_loss_exponent,
        "mu_los_db": mu_los_db,
        "mu_nlos_db": mu_nlos_db,
        "C": C,
        "D": D,
    }
    origin = positions_m.mean(dim=0)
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
        positions_m.expand(batch, -1, -1),
        torch.ones(batch, positions_m.shape[0], dtype=positions_m.dtype),
        theta,
        phi,
        wavelength(carrier_frequency),
        efficiency,
    )
    elevation = elevation_angle_deg(torch.full_like(distances_m, float(origin[2])), distances_m)
    return RateDistance(
        distance_m=distances_m,
        slant_distance_m=slant,
        elevation_deg=elevation,
        los_probability=los_probability(elevation, C, D),
        gain_cb=gain,
        rate_bps_cb=transmission_rate(slant, elevation, gain * total_power_w, **rate),
        rate_bps_single=transmission_rate(
            slant, elevation, torch.full_like(slant, efficiency * single_power_w), **rate
        ),
    )


def distance_at_rate(
    rate_bps: float,
    positions_m: Tensor,
    bracket_m: tuple[float, float] = (10.0, 1e6),
    /,
    **link: float,
) -> float:
    """Horizontal distance [m] at which the CB array of :func:`rate_vs_distance` gets ``rate_bps``.

    The rate decreases with distance, so the root is unique; found by Brent's method on
    ``log(distance)``.

    Args:
        rate_bps: the rate [bit/s].
        positions_m: ``[N, 3]`` float64 UAV positions [m].
        bracket_m: the distances searched [m] (positional, so that ``link`` is only
            :func:`rate_vs_distance`'s).
        link: the keyword arguments of :func:`rate_vs_distance`.

    Raises:
        ValueError: ``rate_bps`` is not reached inside ``bracket_m``.
    """

    def excess(log_distance: float) -> float:
        distance = positions_m.new_tensor([math.exp(log_distance)])
        rate = rate_vs_distance(positions_m, distance, **link).rate_bps_cb
        return math.log(float(rate[0]) / rate_bps)

    low, high = (math.log(b) for b in bracket_m)
    if not excess(low) > 0 > excess(high):
        raise ValueError(f"rate_bps must be reached between {bracket_m} m, got {rate_bps}")
    return math.exp(brentq(excess, low, high, xtol=1e-10))
