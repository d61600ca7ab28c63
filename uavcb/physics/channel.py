"""Air-to-ground channel of the UVAA: LoS probability, channel power gain, noise and rate.

Paper Sec. 3.1, Eq. 1-3 (``eq:LoS_probability``, ``eq:channel_power_gain``,
``eq:transmission_rate``). Inputs in SI units except the elevation angle, which the
Al-Hourani LoS model takes in degrees, and dB quantities, converted to linear here only.
"""

from __future__ import annotations

import math

import torch
from scipy.constants import c as SPEED_OF_LIGHT
from torch import Tensor

__all__ = [
    "SPEED_OF_LIGHT",
    "wavelength",
    "db_to_linear",
    "elevation_angle_deg",
    "los_probability",
    "channel_power_gain",
    "noise_power",
    "transmission_rate",
]


def wavelength(carrier_frequency_hz: float) -> float:
    """Carrier wavelength ``lambda = c / f_c`` [m]."""
    return SPEED_OF_LIGHT / carrier_frequency_hz


def db_to_linear(value_db: float) -> float:
    """``10^(value_db / 10)``."""
    return 10.0 ** (value_db / 10.0)


def elevation_angle_deg(height_m: Tensor, horizontal_distance_m: Tensor) -> Tensor:
    """Elevation angle of a link above the ground plane [deg], ``atan2(h, rho)``.

    Args:
        height_m: ``[...]`` height difference between the aerial end and the ground end [m].
        horizontal_distance_m: ``[...]`` horizontal distance [m].
    """
    return torch.rad2deg(torch.atan2(height_m, horizontal_distance_m))


def los_probability(elevation_deg: Tensor, C: float = 10.0, D: float = 0.6) -> Tensor:
    """LoS probability ``1 / (1 + C exp(-D (theta - C)))`` (paper Eq. 1, Al-Hourani 2014).

    Args:
        elevation_deg: ``[...]`` elevation angle of the link [deg].
        C, D: environment parameters (suburban-like defaults of the paper).

    Returns:
        ``[...]`` probability in ``(0, 1)``.
    """
    return torch.sigmoid(D * (elevation_deg - C) - math.log(C))


def channel_power_gain(
    distance_m: Tensor,
    elevation_deg: Tensor,
    carrier_frequency: float = 2.4e9,
    path_loss_exponent: float = 2.0,
    mu_los_db: float = 3.0,
    mu_nlos_db: float = 23.0,
    C: float = 10.0,
    D: float = 0.6,
) -> Tensor:
    """Average channel power gain (paper Eq. 2).

    ``g_c = K_o^-1 d^-alpha [P_LoS mu_LoS + P_NLoS mu_NLoS]^-1`` with ``K_o = (4 pi f_c / c)^2``.

    Args:
        distance_m: ``[...]`` distance from the UVAA origin to the BS [m].
        elevation_deg: ``[...]`` elevation angle of the link [deg].

    Returns:
        ``[...]`` linear power gain.
    """
    k_o = (4.0 * math.pi * carrier_frequency / SPEED_OF_LIGHT) ** 2
    p_los = los_probability(elevation_deg, C, D)
    attenuation = p_los * db_to_linear(mu_los_db) + (1.0 - p_los) * db_to_linear(mu_nlos_db)
    return 1.0 / (k_o * distance_m.pow(path_loss_exponent) * attenuation)


def noise_power(bandwidth_hz: float, noise_psd_dbm_hz: float = -157.0) -> float:
    """Noise power ``sigma^2 = N_0 B`` [W] from a PSD in dBm/Hz."""
    return db_to_linear(noise_psd_dbm_hz - 30.0) * bandwidth_hz


def transmission_rate(
    distance: Tensor,
    elevation_deg: Tensor,
    gain_times_power: Tensor,
    bandwidth: float,
    carrier_frequency: float = 2.4e9,
    noise_psd_dbm_hz: float = -157.0,
    path_loss_exponent: float = 2.0,
    mu_los_db: float = 3.0,
    mu_nlos_db: float = 23.0,
    C: float = 10.0,
    D: float = 0.6,
) -> Tensor:
    """Transmission rate ``R = B log2(1 + g_c P_t G / sigma^2)`` (paper Eq. 3).

    Args:
        distance: ``[...]`` UVAA origin to BS distance [m].
        elevation_deg: ``[...]`` elevation angle of the link [deg].
        gain_times_power: ``[...]`` array gain times total transmit power ``G P_t`` [W].
        bandwidth: transmission bandwidth ``B`` [Hz].

    Returns:
        ``[...]`` rate [bit/s].
    """
    g_c = channel_power_gain(
        distance, elevation_deg, carrier_frequency, path_loss_exponent, mu_los_db, mu_nlos_db, C, D
    )
    snr = g_c * gain_times_power / noise_power(bandwidth, noise_psd_dbm_hz)
    return bandwidth * torch.log2(1.0 + snr)
