"""Hover position errors (uavcb.physics.position): closed forms against Monte-Carlo."""

from __future__ import annotations

import math

import pytest
import torch

from uavcb.physics import array_factor, array_gain, array_power_integral, steering_phases
from uavcb.physics.position import (
    closed_loop_coupling,
    expected_gain_position,
    expected_peak_power_position,
    expected_power_integral_position,
    position_coherence,
)

F64 = torch.float64
WAVELENGTH = 0.125
DRAWS = 100_000
SIGMAS = (0.002, 0.01, 0.02, 0.05, 0.5)


@pytest.fixture(scope="module")
def array() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eight elements about 0.4 m apart (a few wavelengths), random weights, a low BS."""
    generator = torch.Generator().manual_seed(3)
    positions = 0.4 * torch.randn(8, 3, generator=generator, dtype=F64)
    weights = torch.rand(8, generator=generator, dtype=F64)
    return positions, weights, torch.tensor(1.65, dtype=F64), torch.tensor(0.7, dtype=F64)


def _check(samples: torch.Tensor, closed: torch.Tensor) -> None:
    """The closed form lies within 5 standard errors of the Monte-Carlo mean."""
    error = 5.0 * float(samples.std()) / math.sqrt(samples.numel()) + 1e-12
    assert abs(float(samples.mean()) - float(closed)) <= error


@pytest.mark.parametrize("sigma", SIGMAS)
def test_expectations_match_monte_carlo(array, sigma: float) -> None:
    positions, weights, theta, phi = array
    generator = torch.Generator().manual_seed(int(sigma * 1e4))
    true = positions + sigma * torch.randn(DRAWS, 8, 3, generator=generator, dtype=F64)
    many = weights.expand(DRAWS, -1)
    nominal_phases = steering_phases(positions, theta, phi, WAVELENGTH).expand(DRAWS, -1)
    peak = array_factor(
        true, many, nominal_phases, theta.expand(DRAWS, 1), phi.expand(DRAWS, 1), WAVELENGTH
    )
    _check(
        peak.abs().square()[:, 0],
        expected_peak_power_position(weights, sigma, WAVELENGTH, "open"),
    )
    _check(
        array_power_integral(true, many, nominal_phases, WAVELENGTH),
        expected_power_integral_position(positions, weights, theta, phi, WAVELENGTH, sigma),
    )
    realigned = steering_phases(true, theta.expand(DRAWS), phi.expand(DRAWS), WAVELENGTH)
    _check(
        array_power_integral(true, many, realigned, WAVELENGTH),
        expected_power_integral_position(
            positions, weights, theta, phi, WAVELENGTH, sigma, "closed"
        ),
    )


def test_error_free_limit_and_coherence(array) -> None:
    positions, weights, theta, phi = array
    exact = array_gain(positions, weights, theta, phi, WAVELENGTH)
    for sync in ("open", "closed"):
        gain = expected_gain_position(positions, weights, theta, phi, WAVELENGTH, 0.0, sync)
        torch.testing.assert_close(gain, exact, rtol=1e-12, atol=0.0)
    # 1 cm at 2.4 GHz: a 29 deg phase error, rho^2 = 0.78 (docs/assumptions.md)
    rho = position_coherence(0.01, 0.12491)
    assert rho**2 == pytest.approx(0.777, abs=1e-3)
    # huge errors: open loop keeps only the incoherent sum; closed loop keeps the peak and
    # loses the cross terms (each ~1 / (4 k^2 sigma^2)), so the gain tends to (sum I)^2 / sum I^2
    incoherent, coherent = weights.square().sum(), weights.sum().square()
    open_gain = expected_gain_position(positions, weights, theta, phi, WAVELENGTH, 10.0)
    closed_gain = expected_gain_position(positions, weights, theta, phi, WAVELENGTH, 10.0, "closed")
    torch.testing.assert_close(open_gain, torch.tensor(1.0, dtype=F64), rtol=1e-9, atol=0.0)
    torch.testing.assert_close(closed_gain, coherent / incoherent, rtol=1e-3, atol=0.0)


def test_closed_loop_coupling_is_stable_and_bounded() -> None:
    """Along the BS direction at sigma = 0 (q + w = 0 on the principal branch) and at large
    sigma (sinh overflow) the coupling is finite and at most 1 in magnitude."""
    u0 = torch.tensor([1.0, 0.0, 0.0], dtype=F64)
    d = torch.tensor([[-0.7, 0.0, 0.0], [0.0, 0.6, 0.0], [0.3, 0.2, 0.1]], dtype=F64)
    k = 2 * math.pi / WAVELENGTH
    exact = torch.cos(k * d[:, 0]) * torch.sin(k * d.norm(dim=-1)) / (k * d.norm(dim=-1))
    torch.testing.assert_close(closed_loop_coupling(d, u0, 0.0, WAVELENGTH), exact)
    far = closed_loop_coupling(d, u0, 5.0, WAVELENGTH)
    assert torch.isfinite(far).all() and far.abs().max() <= 1.0
