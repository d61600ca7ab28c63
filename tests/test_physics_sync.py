"""Phase errors of the UVAA: von Mises sampling and expected coherent power (paper Eq. 24-25)."""

from __future__ import annotations

import contextlib
import math
import signal
from collections.abc import Iterator

import numpy as np
import pytest
import scipy.special
import scipy.stats
import torch

from uavcb.physics import expected_coherent_power, mean_resultant_length, sample_von_mises

F64 = torch.float64


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail (instead of hanging the suite) when the body runs longer than ``seconds``."""
    if not hasattr(signal, "setitimer"):
        pytest.skip("needs SIGALRM")

    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"did not finish within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# --- mean resultant length rho = I1 / I0 --------------------------------------------------------


def test_mean_resultant_length_matches_scipy_bessel() -> None:
    gamma = np.array([1e-3, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 50.0, 300.0])
    rho = mean_resultant_length(torch.from_numpy(gamma))
    np.testing.assert_allclose(
        rho.numpy(), scipy.special.i1(gamma) / scipy.special.i0(gamma), rtol=1e-12
    )


def test_mean_resultant_length_limits() -> None:
    assert float(mean_resultant_length(0.0)) == 0.0
    assert float(mean_resultant_length(1e-4)) == pytest.approx(0.5e-4, rel=1e-6)  # ~ gamma / 2
    # ~ 1 - 1 / (2 gamma) for large gamma; finite far beyond where I0 overflows (gamma ~ 700).
    for gamma in (1e3, 1e5, 1e8):
        assert float(mean_resultant_length(gamma)) == pytest.approx(1 - 0.5 / gamma, abs=1e-6)
    assert float(mean_resultant_length(1e12)) == pytest.approx(1.0, abs=1e-11)
    rho32 = mean_resultant_length(torch.tensor([2.0, 1e4], dtype=torch.float32))
    assert rho32.dtype == torch.float32
    assert bool(torch.isfinite(rho32).all())


# --- sampling ------------------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0.5, 2.0, 10.0, 50.0])
def test_samples_have_the_mean_resultant_length(gamma: float, generator) -> None:
    eps = sample_von_mises(gamma, (400_000,), generator=generator)
    assert eps.dtype == F64
    assert float(eps.abs().max()) <= math.pi
    rho = float(mean_resultant_length(gamma))
    assert float(torch.cos(eps).mean()) == pytest.approx(rho, rel=1e-2)
    assert abs(float(torch.sin(eps).mean())) < 5e-3  # zero circular mean


@pytest.mark.parametrize("gamma", [0.3, 1.0, 4.0, 25.0])
def test_samples_follow_scipy_von_mises(gamma: float) -> None:
    generator = torch.Generator().manual_seed(7)
    eps = sample_von_mises(gamma, (20_000,), generator=generator).numpy()
    result = scipy.stats.kstest(eps, scipy.stats.vonmises(gamma).cdf)
    assert result.pvalue > 0.01


def test_sampling_is_reproducible_under_a_seed() -> None:
    first = sample_von_mises(3.0, (4, 16), generator=torch.Generator().manual_seed(11))
    again = sample_von_mises(3.0, (4, 16), generator=torch.Generator().manual_seed(11))
    other = sample_von_mises(3.0, (4, 16), generator=torch.Generator().manual_seed(12))
    assert first.shape == (4, 16)
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


def test_per_element_concentration_broadcasts(generator) -> None:
    gamma = torch.tensor([0.5, 20.0], dtype=F64)
    eps = sample_von_mises(gamma, (200_000, 2), generator=generator)
    np.testing.assert_allclose(
        torch.cos(eps).mean(0).numpy(), mean_resultant_length(gamma), rtol=1e-2
    )


def test_float32_samples(generator) -> None:
    eps = sample_von_mises(2.0, (200_000,), generator=generator, dtype=torch.float32)
    assert eps.dtype == torch.float32
    assert float(torch.cos(eps).mean()) == pytest.approx(
        float(mean_resultant_length(2.0)), rel=1e-2
    )


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_invalid_concentration_raises(bad: float) -> None:
    with pytest.raises(ValueError, match="concentration"):
        sample_von_mises(bad, (3,))


@pytest.mark.parametrize(
    ("dtype", "gamma"),
    [(torch.float32, 1e-5), (torch.float32, 1e8), (F64, 1e-9), (F64, 1e17)],
    ids=["float32-small", "float32-large", "float64-small", "float64-large"],
)
def test_sampler_terminates_for_extreme_concentrations(dtype: torch.dtype, gamma: float) -> None:
    # Regression: with Best & Fisher's textbook r = (1 + rho^2) / (2 rho),
    # rho = (tau - sqrt(2 tau)) / (2 kappa), rho cancels to 0 for small kappa (r = inf, f = nan)
    # and r rounds to 1 for large kappa (c = 0): no proposal was ever accepted, the loop hung.
    generator = torch.Generator().manual_seed(3)
    with time_limit(1.5):
        eps = sample_von_mises(gamma, (10_000,), generator=generator, dtype=dtype).double()
    if gamma < 1.0:  # nearly uniform on [-pi, pi]
        assert float(eps.std()) == pytest.approx(math.pi / math.sqrt(3.0), rel=2e-2)
    else:  # nearly normal with variance 1 / gamma
        assert float(eps.std()) == pytest.approx(gamma**-0.5, rel=3e-2)


def test_float32_samples_resolve_tight_phase_errors() -> None:
    # Regression: acos(f), f = 1 - eps^2 / 2, evaluated in float32 quantises eps to ~3.5e-4 rad;
    # at gamma = 1e7 only a few dozen distinct values remained and the spread was 4 % too small.
    gamma = 1e7
    eps = sample_von_mises(
        gamma, (100_000,), generator=torch.Generator().manual_seed(5), dtype=torch.float32
    ).double()
    assert float(eps.std()) == pytest.approx(gamma**-0.5, rel=2e-2)
    assert torch.unique(eps).numel() > 10_000


# --- expected coherent power -----------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0.7, 3.0, 30.0])
def test_expected_coherent_power_matches_monte_carlo(gamma: float, generator) -> None:
    weights = 0.1 + 0.9 * torch.rand(16, generator=generator, dtype=F64)
    eps = sample_von_mises(gamma, (100_000, 16), generator=generator)
    af = torch.complex(weights * torch.cos(eps), weights * torch.sin(eps)).sum(-1)
    monte_carlo = float(af.abs().square().mean())
    rho = float(mean_resultant_length(gamma))
    s1, s2 = float(weights.sum()), float(weights.square().sum())
    by_hand = s2 + rho**2 * (s1**2 - s2)
    closed = float(expected_coherent_power(weights, gamma))
    assert closed == pytest.approx(by_hand, rel=1e-12)
    assert monte_carlo == pytest.approx(closed, rel=1e-2)


def test_expected_coherent_power_limits_and_batch(generator) -> None:
    weights = torch.rand(3, 5, 16, generator=generator, dtype=F64)
    coherent = weights.sum(-1).square()
    incoherent = weights.square().sum(-1)
    perfect = expected_coherent_power(weights, 1e12)
    random_phase = expected_coherent_power(weights, 1e-12)
    assert perfect.shape == random_phase.shape == (3, 5)
    torch.testing.assert_close(perfect, coherent, rtol=1e-9, atol=0.0)
    torch.testing.assert_close(random_phase, incoherent, rtol=1e-9, atol=0.0)
    per_task = torch.linspace(0.5, 50.0, 5, dtype=F64)
    batched = expected_coherent_power(weights, per_task)
    for j in range(5):
        single = expected_coherent_power(weights[:, j], float(per_task[j]))
        torch.testing.assert_close(batched[:, j], single, rtol=1e-12, atol=0.0)
    weights32 = weights.float()
    assert expected_coherent_power(weights32, 2.0).dtype == torch.float32
