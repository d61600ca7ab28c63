"""UVAA array factor, phase compensation (Eq. 5-6) and the exact closed-form gain (Eq. 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcb.physics import (
    array_factor,
    array_gain,
    direction_to,
    directivity,
    directivity_quadrature,
    pairwise_distances,
    steering_phases,
    unit_vector,
    wavelength,
)

LAMBDA = wavelength(2.4e9)
K = 2.0 * math.pi / LAMBDA
F64 = torch.float64
# (48, 96) Gauss-Legendre x trapezoid nodes integrate |AF|^2 of arrays up to ~5 lambda across to
# machine precision (k d_max ~ 33 rad); measured error < 1e-14.
QUAD_GRID = (48, 96)


def random_directions(n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` directions uniform on the sphere, float64."""
    theta = torch.acos(2.0 * torch.rand(n, generator=generator, dtype=F64) - 1.0)
    phi = (2.0 * torch.rand(n, generator=generator, dtype=F64) - 1.0) * math.pi
    return theta, phi


def paper_box(shape: tuple[int, ...], generator: torch.Generator) -> torch.Tensor:
    """Positions uniform in the paper's 100 m x 100 m x [100, 120] m flight box, float64."""
    low = torch.tensor([-50.0, -50.0, 100.0], dtype=F64)
    high = torch.tensor([50.0, 50.0, 120.0], dtype=F64)
    return low + (high - low) * torch.rand(*shape, 3, generator=generator, dtype=F64)


# --- closed forms ------------------------------------------------------------------------------


@pytest.mark.parametrize("spacing_wavelengths", [0.05, 0.25, 0.5, 0.7, 1.0, 1.37, 3.3])
def test_two_elements_broadside(spacing_wavelengths: float) -> None:
    d = spacing_wavelengths * LAMBDA
    positions = torch.tensor([[-d / 2, 0.0, 100.0], [d / 2, 0.0, 100.0]], dtype=F64)
    weights = torch.ones(2, dtype=F64)
    expected = 2.0 / (1.0 + np.sin(K * d) / (K * d))
    # Broadside to the x axis: +z, +y, and a ground direction in the y-z plane.
    for theta, phi in [(0.0, 0.0), (math.pi / 2, math.pi / 2), (2.5, -math.pi / 2)]:
        gain = array_gain(
            positions, weights, torch.tensor(theta, dtype=F64), torch.tensor(phi, dtype=F64), LAMBDA
        )
        assert float(gain) == pytest.approx(expected, rel=1e-12)


def test_two_elements_endfire() -> None:
    # Steered along the axis, S_12 = cos(k d) sinc(k d): D = 2 / (1 + sin(2 k d) / (2 k d)).
    d = 0.3 * LAMBDA
    positions = torch.tensor([[0.0, 0.0, 0.0], [d, 0.0, 0.0]], dtype=F64)
    gain = array_gain(
        positions,
        torch.ones(2, dtype=F64),
        torch.tensor(math.pi / 2, dtype=F64),
        torch.tensor(0.0, dtype=F64),
        LAMBDA,
    )
    expected = 2.0 / (1.0 + np.sin(2 * K * d) / (2 * K * d))
    assert float(gain) == pytest.approx(expected, rel=1e-12)


def test_half_wavelength_ula_has_directivity_n_in_every_direction(generator) -> None:
    n = 16
    positions = torch.zeros(n, 3, dtype=F64)
    positions[:, 0] = torch.arange(n, dtype=F64) * (LAMBDA / 2)
    theta, phi = random_directions(12, generator)
    theta = torch.cat([theta, torch.tensor([math.pi / 2, 0.0, math.pi], dtype=F64)])  # endfire,
    phi = torch.cat([phi, torch.tensor([0.0, 0.0, 0.0], dtype=F64)])  # zenith and nadir
    gain = array_gain(positions.expand(15, n, 3), torch.ones(15, n, dtype=F64), theta, phi, LAMBDA)
    torch.testing.assert_close(gain, torch.full((15,), 16.0, dtype=F64), rtol=1e-9, atol=0.0)


def test_half_wavelength_ula_tapered_weights() -> None:
    # S = identity at lambda/2 spacing, so D = (sum I)^2 / sum I^2 for any weights.
    n = 16
    positions = torch.zeros(n, 3, dtype=F64)
    positions[:, 2] = torch.arange(n, dtype=F64) * (LAMBDA / 2)
    weights = torch.linspace(0.1, 1.0, n, dtype=F64)
    gain = array_gain(
        positions, weights, torch.tensor(1.9, dtype=F64), torch.tensor(0.4, dtype=F64), LAMBDA
    )
    expected = float(weights.sum() ** 2 / weights.square().sum())
    assert float(gain) == pytest.approx(expected, rel=1e-9)


def test_colocated_elements_have_unit_directivity() -> None:
    # All elements at one point act as one isotropic radiator: S is all ones, D = 1.
    positions = torch.tensor([[3.0, -2.0, 105.0]] * 4, dtype=F64)
    weights = torch.tensor([0.2, 0.5, 0.9, 1.0], dtype=F64)
    gain = array_gain(
        positions, weights, torch.tensor(2.2, dtype=F64), torch.tensor(-1.0, dtype=F64), LAMBDA
    )
    assert float(gain) == pytest.approx(1.0, rel=1e-12)


def test_pairwise_distances(generator) -> None:
    positions = paper_box((2, 7), generator)
    distances = pairwise_distances(positions)
    assert distances.shape == (2, 7, 7)
    points = positions.numpy()
    expected = np.linalg.norm(points[:, :, None, :] - points[:, None, :, :], axis=-1)
    np.testing.assert_allclose(distances.numpy(), expected, rtol=1e-14, atol=0.0)
    assert bool((torch.diagonal(distances, dim1=-2, dim2=-1) == 0).all())
    # float32 keeps full relative accuracy for ~1 m separations of points ~100 m from the origin.
    single = pairwise_distances(positions.float()).double()
    off_diagonal = ~torch.eye(7, dtype=torch.bool)
    relative = ((single - distances) / distances.clamp_min(1e-300))[:, off_diagonal]
    assert float(relative.abs().max()) < 1e-5


def test_precomputed_separation_gives_the_same_gain(generator) -> None:
    positions = paper_box((4, 16), generator)
    weights = torch.rand(4, 16, generator=generator, dtype=F64)
    theta, phi = random_directions(4, generator)
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    reused = array_gain(
        positions, weights, theta, phi, LAMBDA, separation=pairwise_distances(positions)
    )
    torch.testing.assert_close(reused, gain, rtol=1e-15, atol=0.0)


# --- closed form against the quadrature reference ----------------------------------------------


@pytest.mark.parametrize("n", [2, 5, 16])
@pytest.mark.parametrize("extent_wavelengths", [0.3, 1.0, 3.0])
def test_closed_form_equals_quadrature(n: int, extent_wavelengths: float, generator) -> None:
    tasks = 3
    positions = torch.rand(tasks, n, 3, generator=generator, dtype=F64) - 0.5
    positions = positions * (extent_wavelengths * LAMBDA) + torch.tensor(
        [7.0, -3.0, 110.0], dtype=F64
    )
    weights = 0.05 + 0.95 * torch.rand(tasks, n, generator=generator, dtype=F64)
    theta, phi = random_directions(tasks, generator)
    closed = array_gain(positions, weights, theta, phi, LAMBDA)
    reference = directivity_quadrature(positions, weights, theta, phi, LAMBDA, *QUAD_GRID)
    torch.testing.assert_close(closed, reference, rtol=1e-10, atol=0.0)


def test_closed_form_equals_quadrature_for_arbitrary_phases(generator) -> None:
    n = 7
    positions = torch.rand(4, n, 3, generator=generator, dtype=F64) * (2.0 * LAMBDA)
    weights = torch.rand(4, n, generator=generator, dtype=F64)
    phases = (2.0 * torch.rand(4, n, generator=generator, dtype=F64) - 1.0) * math.pi
    theta, phi = random_directions(4, generator)
    closed = directivity(positions, weights, phases, theta, phi, LAMBDA)
    reference = directivity_quadrature(
        positions, weights, theta, phi, LAMBDA, *QUAD_GRID, phases=phases
    )
    torch.testing.assert_close(closed, reference, rtol=1e-10, atol=0.0)


def test_coarse_quadrature_is_detectably_wrong(generator) -> None:
    # Guards the comparison above: an under-resolved grid does not agree to 1e-10 by accident.
    positions = torch.rand(16, 3, generator=generator, dtype=F64) * (3.0 * LAMBDA)
    weights = torch.rand(16, generator=generator, dtype=F64)
    theta, phi = torch.tensor(2.0, dtype=F64), torch.tensor(0.5, dtype=F64)
    closed = float(array_gain(positions, weights, theta, phi, LAMBDA))
    coarse = float(directivity_quadrature(positions, weights, theta, phi, LAMBDA, 4, 8))
    assert abs(coarse - closed) / closed > 1e-4


# --- numerics: dtype, batch, degenerate inputs, device -----------------------------------------


def test_float32_agrees_with_float64_on_paper_scale_arrays(generator) -> None:
    positions = paper_box((256, 16), generator)
    weights = torch.rand(256, 16, generator=generator, dtype=F64)
    theta = math.pi / 2 + 0.2 * torch.rand(256, generator=generator, dtype=F64)
    phi = (2.0 * torch.rand(256, generator=generator, dtype=F64) - 1.0) * math.pi
    exact = array_gain(positions, weights, theta, phi, LAMBDA)
    single = array_gain(positions.float(), weights.float(), theta.float(), phi.float(), LAMBDA)
    assert single.dtype == torch.float32
    relative = ((single.double() - exact) / exact).abs().max()
    assert float(relative) < 1e-3


def test_batch_shapes(generator) -> None:
    n = 5
    positions = paper_box((2, 3, n), generator)
    weights = torch.rand(2, 3, n, generator=generator, dtype=F64)
    theta, phi = (t.reshape(2, 3) for t in random_directions(6, generator))
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    assert gain.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            single = array_gain(positions[i, j], weights[i, j], theta[i, j], phi[i, j], LAMBDA)
            assert single.shape == ()
            assert float(gain[i, j]) == pytest.approx(float(single), rel=1e-12)
    # A shared direction broadcasts over the batch.
    shared = array_gain(positions, weights, theta[0, 0], phi[0, 0], LAMBDA)
    assert shared.shape == (2, 3)
    assert float(shared[0, 0]) == pytest.approx(float(gain[0, 0]), rel=1e-12)
    factor = array_factor(
        positions,
        weights,
        torch.zeros(2, 3, n, dtype=F64),
        theta.unsqueeze(-1).expand(2, 3, 4),
        phi.unsqueeze(-1).expand(2, 3, 4),
        LAMBDA,
    )
    assert factor.shape == (2, 3, 4)
    assert factor.is_complex()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_zero_weights_give_zero_gain(dtype: torch.dtype, generator) -> None:
    positions = paper_box((3, 4), generator).to(dtype)
    weights = torch.rand(3, 4, generator=generator, dtype=F64).to(dtype)
    weights[1] = 0.0
    weights = weights.requires_grad_()
    theta = torch.full((3,), 1.8, dtype=dtype)
    phi = torch.full((3,), -0.3, dtype=dtype)
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    value = gain.detach()
    assert float(value[1]) == 0.0
    assert bool(torch.isfinite(value).all())
    assert bool((value[[0, 2]] > 0).all())
    (grad,) = torch.autograd.grad(gain.sum(), weights)
    assert bool(torch.isfinite(grad).all())


def test_gain_is_differentiable_in_positions_and_weights(generator) -> None:
    # Analytic gradients (autograd) against central differences, float64.
    positions = torch.rand(2, 5, 3, generator=generator, dtype=F64) * (2.0 * LAMBDA)
    weights = 0.1 + 0.9 * torch.rand(2, 5, generator=generator, dtype=F64)
    theta, phi = random_directions(2, generator)
    positions.requires_grad_()
    weights.requires_grad_()
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    grad_positions, grad_weights = torch.autograd.grad(gain.sum(), (positions, weights))
    assert bool(torch.isfinite(grad_weights).all())
    assert bool(torch.isfinite(grad_positions).all()), "non-finite d gain / d positions"
    assert torch.autograd.gradcheck(
        lambda p, w: array_gain(p, w, theta, phi, LAMBDA), (positions, weights)
    )


def test_efficiency_scales_the_gain(generator) -> None:
    positions = paper_box((8, 16), generator)
    weights = torch.rand(8, 16, generator=generator, dtype=F64)
    theta, phi = random_directions(8, generator)
    lossless = array_gain(positions, weights, theta, phi, LAMBDA)
    lossy = array_gain(positions, weights, theta, phi, LAMBDA, efficiency=0.63)
    torch.testing.assert_close(lossy, 0.63 * lossless, rtol=1e-14, atol=0.0)


def test_steering_phases_make_the_array_factor_sum_of_weights(generator) -> None:
    positions = paper_box((6, 16), generator)
    weights = torch.rand(6, 16, generator=generator, dtype=F64)
    theta, phi = random_directions(6, generator)
    phases = steering_phases(positions, theta, phi, LAMBDA)
    factor = array_factor(
        positions, weights, phases, theta.unsqueeze(-1), phi.unsqueeze(-1), LAMBDA
    ).squeeze(-1)
    torch.testing.assert_close(factor.abs(), weights.sum(-1), rtol=1e-9, atol=0.0)
    # Relative to the centroid the compensated AF is real and positive.
    torch.testing.assert_close(factor.imag, torch.zeros(6, dtype=F64), rtol=0.0, atol=1e-9)
    # Any other direction gets less (triangle inequality is strict for a generic 3-D array).
    off = array_factor(
        positions, weights, phases, theta.unsqueeze(-1) + 0.01, phi.unsqueeze(-1), LAMBDA
    ).squeeze(-1)
    assert bool((off.abs() < weights.sum(-1)).all())


def test_direction_to_quadrants_and_hemisphere() -> None:
    source = torch.tensor([10.0, 20.0, 110.0], dtype=F64)
    offsets = torch.tensor(
        [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [3.0, 0.0, -110.0]], dtype=F64
    )
    theta, phi, distance = direction_to(source, source + offsets * 1000.0)
    np.testing.assert_allclose(
        phi[:3].numpy(), [-3 * math.pi / 4, -math.pi / 4, 3 * math.pi / 4], atol=1e-12
    )
    np.testing.assert_allclose(theta[:3].numpy(), [math.pi / 2] * 3, atol=1e-12)
    assert float(theta[3]) > math.pi / 2  # a ground BS is below the array
    assert float(theta[3]) == pytest.approx(math.pi - math.atan2(3.0, 110.0), rel=1e-12)
    np.testing.assert_allclose(distance.numpy(), 1000.0 * offsets.norm(dim=-1).numpy(), rtol=1e-12)


def test_direction_to_round_trips_with_unit_vector(generator) -> None:
    source = paper_box((10,), generator)
    target = torch.randn(10, 3, generator=generator, dtype=F64) * 5000.0
    theta, phi, distance = direction_to(source, target)
    rebuilt = source + distance.unsqueeze(-1) * unit_vector(theta, phi)
    torch.testing.assert_close(rebuilt, target, rtol=0.0, atol=1e-8)


def test_gain_is_invariant_to_translating_the_array(generator) -> None:
    positions = paper_box((5, 16), generator)
    weights = torch.rand(5, 16, generator=generator, dtype=F64)
    theta, phi = random_directions(5, generator)
    offset = torch.tensor([1234.5, -2500.25, 317.0], dtype=F64)
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    moved = array_gain(positions + offset, weights, theta, phi, LAMBDA)
    torch.testing.assert_close(moved, gain, rtol=1e-9, atol=0.0)


def test_gain_is_invariant_to_rotating_array_and_direction(generator) -> None:
    positions = torch.rand(16, 3, generator=generator, dtype=F64) * (4.0 * LAMBDA)
    weights = torch.rand(16, generator=generator, dtype=F64)
    theta, phi = torch.tensor(1.1, dtype=F64), torch.tensor(0.2, dtype=F64)
    angle = 0.77  # rotation about z shifts the azimuth only
    c, s = math.cos(angle), math.sin(angle)
    rotation = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=F64)
    gain = array_gain(positions, weights, theta, phi, LAMBDA)
    rotated = array_gain(positions @ rotation.T, weights, theta, phi + angle, LAMBDA)
    assert float(rotated) == pytest.approx(float(gain), rel=1e-9)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gain_runs_on_every_device(device: torch.device, dtype: torch.dtype, generator) -> None:
    positions = paper_box((64, 16), generator)
    weights = torch.rand(64, 16, generator=generator, dtype=F64)
    theta, phi = random_directions(64, generator)
    reference = array_gain(positions, weights, theta, phi, LAMBDA)
    gain = array_gain(
        *(t.to(device=device, dtype=dtype) for t in (positions, weights, theta, phi)), LAMBDA
    )
    assert gain.device.type == device.type
    assert gain.dtype == dtype
    rel = 1e-3 if dtype == torch.float32 else 1e-9
    torch.testing.assert_close(gain.cpu().double(), reference, rtol=rel, atol=0.0)
