"""Seedable Gamma and Beta samplers.

``torch.distributions.Gamma`` / ``Beta`` sample through ``torch._standard_gamma`` /
``torch._sample_dirichlet``, which read only the global RNG and accept no ``torch.Generator``.
Rollouts draw from a generator owned by the run, so these samplers build on
``torch.randn`` / ``torch.rand`` with an explicit ``generator``: a sample is a pure function of the
generator state, on any device.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["sample_gamma", "sample_beta"]


def sample_gamma(concentration: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """Samples of Gamma(concentration, rate 1), one per element.

    Marsaglia & Tsang (2000), "A simple method for generating gamma variables", for shape
    ``s = a + 1 >= 1``: with ``d = s - 1/3``, ``c = 1 / sqrt(9 d)``, ``x ~ N(0, 1)``,
    ``u ~ U(0, 1)`` and ``v = (1 + c x)^3``, accept ``d v`` when ``v > 0`` and
    ``log u < x^2 / 2 + d - d v + d log v`` (acceptance above 95 % for every ``s >= 1``). The
    boost ``Gamma(a) = Gamma(a + 1) U^(1/a)`` (their Sec. 6) then holds for every ``a > 0``.
    Each rejection round draws full-size normals and uniforms, so the result does not depend on
    which elements were still pending.

    Args:
        concentration: shape parameter ``a > 0``, any shape ``[...]``; not differentiated.
        generator: RNG on ``concentration.device``; the global RNG when ``None``.

    Returns:
        ``[...]`` samples, dtype and device of ``concentration``.

    Raises:
        ValueError: a concentration is not finite and positive (the rejection loop would never
            end).
    """
    if not bool((torch.isfinite(concentration) & (concentration > 0)).all()):
        raise ValueError("concentration: every element must be finite and > 0")
    shape_boosted = concentration.detach() + 1.0
    d = shape_boosted - 1.0 / 3.0
    c = torch.rsqrt(9.0 * d)
    sample = torch.zeros_like(d)
    pending = torch.ones_like(d, dtype=torch.bool)
    while bool(pending.any()):
        x = torch.randn(d.shape, generator=generator, dtype=d.dtype, device=d.device)
        u = torch.rand(d.shape, generator=generator, dtype=d.dtype, device=d.device)
        v = (1.0 + c * x) ** 3
        log_v = torch.log(v.clamp_min(torch.finfo(d.dtype).tiny))
        accept = (v > 0) & (torch.log(u) < 0.5 * x**2 + d - d * v + d * log_v)
        sample = torch.where(pending & accept, d * v, sample)
        pending = pending & ~accept
    u = torch.rand(d.shape, generator=generator, dtype=d.dtype, device=d.device)
    return sample * u ** (1.0 / concentration.detach())


def sample_beta(alpha: Tensor, beta: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """Samples of Beta(alpha, beta) as ``X / (X + Y)``, ``X ~ Gamma(alpha)``, ``Y ~ Gamma(beta)``.

    Args:
        alpha: first shape parameter ``> 0``, ``[...]``; not differentiated.
        beta: second shape parameter ``> 0``, same shape as ``alpha``.
        generator: RNG on the parameters' device; the global RNG when ``None``.

    Returns:
        ``[...]`` samples in ``[0, 1]``.
    """
    x, y = sample_gamma(torch.stack((alpha, beta)), generator)
    return x / (x + y)
