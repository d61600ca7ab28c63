"""Phase synchronisation errors of the UVAA (paper Sec. 5.6, Eq. 24-25).

Residual phase errors are modelled as i.i.d. Tikhonov (von Mises) variables with zero mean and
concentration ``gamma`` (``Tikhonov_distribution``). The array factor toward the BS becomes
``AF = sum_i I_i exp(j eps_i)`` (``eq:array_factor_with_phase_error``), whose expected power is

    E|AF|^2 = sum I^2 + rho^2 ((sum I)^2 - sum I^2),   rho = E[cos eps] = I_1(gamma) / I_0(gamma).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = ["mean_resultant_length", "sample_von_mises", "expected_coherent_power"]


def mean_resultant_length(concentration: Tensor | float) -> Tensor:
    """``rho = I_1(gamma) / I_0(gamma)``, computed with scaled Bessel functions (stable).

    Args:
        concentration: ``[...]`` von Mises concentration ``gamma >= 0``.
    """
    gamma = torch.as_tensor(concentration, dtype=torch.float64) if not isinstance(
        concentration, Tensor) else concentration
    return torch.special.i1e(gamma) / torch.special.i0e(gamma)


def sample_von_mises(
    concentration: Tensor | float,
    shape: tuple[int, ...],
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
    device: torch.device | str = "cpu",
) -> Tensor:
    """Zero-mean von Mises samples by Best & Fisher's (1979) rejection algorithm.

    Args:
        concentration: scalar concentration ``gamma > 0`` (or a tensor broadcastable to
            ``shape``).
        shape: output shape.
        generator: torch random generator (seeded reproducibility).

    Returns:
        ``shape`` tensor of angles [rad] in ``[-pi, pi]``.
    """
    kappa = torch.as_tensor(concentration, dtype=dtype, device=device).expand(shape)
    if bool((kappa <= 0).any()):
        raise ValueError("von Mises concentration must be > 0")
    tau = 1.0 + torch.sqrt(1.0 + 4.0 * kappa.square())
    rho = (tau - torch.sqrt(2.0 * tau)) / (2.0 * kappa)
    r = (1.0 + rho.square()) / (2.0 * rho)
    out = torch.empty(shape, dtype=dtype, device=device)
    pending = torch.ones(shape, dtype=torch.bool, device=device)
    while bool(pending.any()):
        u1, u2, u3 = (torch.rand(shape, generator=generator, dtype=dtype, device=device)
                      for _ in range(3))
        z = torch.cos(math.pi * u1)
        f = (1.0 + r * z) / (r + z)
        c = kappa * (r - f)
        accept = (c * (2.0 - c) - u2 > 0) | (torch.log(c / u2) + 1.0 - c >= 0)
        angle = torch.sign(u3 - 0.5) * torch.acos(torch.clamp(f, -1.0, 1.0))
        take = pending & accept
        out = torch.where(take, angle, out)
        pending = pending & ~accept
    return out


def expected_coherent_power(weights: Tensor, concentration: Tensor | float) -> Tensor:
    """Closed-form ``E|sum_i I_i exp(j eps_i)|^2`` under i.i.d. von Mises phase errors.

    Args:
        weights: ``[..., N]`` excitation current weights.
        concentration: von Mises concentration ``gamma`` (scalar or ``[...]``).

    Returns:
        ``[...]`` expected ``|AF|^2`` toward the BS.
    """
    rho = mean_resultant_length(concentration).to(weights.dtype)
    incoherent = weights.square().sum(dim=-1)
    coherent = weights.sum(dim=-1).square()
    return incoherent + rho.square() * (coherent - incoherent)
