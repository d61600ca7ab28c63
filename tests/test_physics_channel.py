"""Air-to-ground channel: LoS probability (Eq. 1), channel gain (Eq. 2), noise and rate (Eq. 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcb.physics import (
    SPEED_OF_LIGHT,
    channel_power_gain,
    db_to_linear,
    elevation_angle_deg,
    los_probability,
    noise_power,
    transmission_rate,
    wavelength,
)

C_LIGHT = 299_792_458.0  # m/s, exact by definition of the metre
F_C = 2.4e9
BANDWIDTH = 10e6


def gain_numpy(distance: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    """Paper Eq. 1-2 by hand: K_o = (4 pi f / c)^2, mu_LoS = 3 dB, mu_NLoS = 23 dB, alpha = 2."""
    k_o = (4 * np.pi * F_C / C_LIGHT) ** 2
    p_los = 1.0 / (1.0 + 10.0 * np.exp(-0.6 * (elevation_deg - 10.0)))
    attenuation = p_los * 10 ** (3 / 10) + (1 - p_los) * 10 ** (23 / 10)
    return 1.0 / (k_o * distance**2 * attenuation)


def test_constants() -> None:
    assert SPEED_OF_LIGHT == C_LIGHT
    assert wavelength(F_C) == pytest.approx(C_LIGHT / F_C, rel=1e-15)
    assert db_to_linear(3.0) == pytest.approx(1.9952623149688795, rel=1e-15)


@pytest.mark.parametrize(
    ("elevation_deg", "expected"),
    [(0.0, 2.48e-4), (10.0, 0.090909), (15.0, 0.66761), (20.0, 0.97581), (30.0, 0.99994)],
)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_los_probability_table(elevation_deg: float, expected: float, dtype: torch.dtype) -> None:
    value = los_probability(torch.tensor(elevation_deg, dtype=dtype))
    assert value.dtype == dtype
    assert float(value) == pytest.approx(expected, rel=1e-3)


def test_los_probability_is_increasing_in_elevation() -> None:
    angles = torch.linspace(-10.0, 90.0, 1001, dtype=torch.float64)
    p = los_probability(angles)
    assert bool((p[angles <= 45.0].diff() > 0).all())  # above ~50 deg it rounds to 1.0
    assert bool((p.diff() >= 0).all())
    assert float(p.min()) > 0.0
    assert float(p.max()) <= 1.0


def test_elevation_angle() -> None:
    angles = elevation_angle_deg(
        torch.tensor([110.0, 110.0, 0.0], dtype=torch.float64),
        torch.tensor([110.0, 0.0, 5000.0], dtype=torch.float64),
    )
    np.testing.assert_allclose(angles.numpy(), [45.0, 90.0, 0.0], rtol=0, atol=1e-12)


def test_channel_power_gain_matches_hand_computation() -> None:
    distance = np.array([[150.0, 1_000.0, 3_000.0], [5_000.0, 9_000.0, 12_000.0]])
    elevation = np.array([[45.0, 6.3, 2.1], [1.26, 0.7, 15.0]])
    gain = channel_power_gain(torch.from_numpy(distance), torch.from_numpy(elevation))
    assert gain.shape == (2, 3)
    np.testing.assert_allclose(gain.numpy(), gain_numpy(distance, elevation), rtol=1e-12)


def test_noise_power() -> None:
    assert noise_power(BANDWIDTH, -157.0) == pytest.approx(10 ** (-18.7) * 1e7, rel=1e-12)
    assert noise_power(1.0, -174.0) == pytest.approx(10 ** (-20.4), rel=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_transmission_rate_matches_independent_formula(dtype: torch.dtype) -> None:
    distance = np.array([300.0, 1_600.0, 9_000.0, 9_000.0])
    elevation = np.array([20.0, 3.9, 0.7, 0.7])
    gain_times_power = np.array([16 * 1.6, 10.0 * 1.6, 14.0 * 1.6, 1.6])
    rate = transmission_rate(
        torch.from_numpy(distance).to(dtype),
        torch.from_numpy(elevation).to(dtype),
        torch.from_numpy(gain_times_power).to(dtype),
        bandwidth=BANDWIDTH,
    )
    assert rate.dtype == dtype
    sigma2 = 10 ** ((-157.0 - 30.0) / 10) * BANDWIDTH
    expected = BANDWIDTH * np.log2(1 + gain_numpy(distance, elevation) * gain_times_power / sigma2)
    rel = 1e-5 if dtype == torch.float32 else 1e-12
    np.testing.assert_allclose(rate.double().numpy(), expected, rtol=rel)


def test_rate_decreases_with_distance() -> None:
    uvaa_height = 110.0
    horizontal = torch.linspace(100.0, 10_000.0, 500, dtype=torch.float64)
    distance = torch.hypot(horizontal, torch.tensor(uvaa_height, dtype=torch.float64))
    elevation = elevation_angle_deg(torch.full_like(horizontal, uvaa_height), horizontal)
    rate = transmission_rate(distance, elevation, torch.full_like(distance, 16 * 1.6), BANDWIDTH)
    assert bool((rate.diff() < 0).all())
    # At a fixed elevation the rate falls with distance alone.
    fixed = transmission_rate(
        distance, torch.full_like(distance, 5.0), torch.full_like(distance, 1.6), BANDWIDTH
    )
    assert bool((fixed.diff() < 0).all())


def test_rate_is_linear_in_bandwidth_at_fixed_snr() -> None:
    # R / B = log2(1 + SNR) with sigma^2 proportional to B: doubling B doubles R at half the SNR.
    d = torch.tensor([2_000.0], dtype=torch.float64)
    e = torch.tensor([3.0], dtype=torch.float64)
    gp = torch.tensor([8.0], dtype=torch.float64)
    r1 = transmission_rate(d, e, gp, BANDWIDTH)
    r2 = transmission_rate(d, e, 2 * gp, 2 * BANDWIDTH)
    assert float(r2) == pytest.approx(2 * float(r1), rel=1e-12)
    assert math.isfinite(float(r1))
