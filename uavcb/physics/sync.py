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
    gamma = (
        torch.as_tensor(concentration, dtype=torch.float64)
        if not isinstance(concentration, Tensor)
        else concentration
    )
    return torch.special.i1e(gamma) / torch.special.i0e(gamma)


_NORMAL_LIMIT = 1e6
"""Above this concentration the von Mises law is sampled as its normal limit N(0, 1/gamma)
(the densities differ by O(1/gamma))."""


def sample_von_mises(
    concentration: Tensor | float,
    shape: tuple[int, ...],
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float64,
    device: torch.device | str = "cpu",
) -> Tensor:
    """Zero-mean von Mises samples: Best & Fisher's (1979) rejection algorithm.

    Computed in float64 with the cancellation-free proposal parameter
    ``r = s + sqrt(1 + s^2)``, ``s = 1 / (2 gamma)`` (as NumPy does), so it terminates for any
    ``gamma > 0``; above ``gamma = 1e6`` the normal limit is used.

    Args:
        concentration: concentration ``gamma > 0``, a scalar or a tensor broadcastable to
            ``shape``.
        shape: output shape.
        generator: torch random generator (seeded reproducibility).
        dtype: dtype of the result.

    Returns:
        ``shape`` tensor of angles [rad] in ``[-pi, pi]``.
    """
    kappa = torch.as_tensor(concentration, dtype=torch.float64, device=device).expand(shape)
    if not bool(((kappa > 0) & torch.isfinite(kappa)).all()):
        raise ValueError("von Mises concentration must be finite and > 0")

    def uniform() -> Tensor:
        return torch.rand(shape, generator=generator, dtype=torch.float64, device=device)

    half_inverse = 0.5 / kappa
    r = half_inverse + torch.sqrt(1.0 + half_inverse.square())
    out = torch.zeros(shape, dtype=torch.float64, device=device)
    pending = kappa <= _NORMAL_LIMIT
    while bool(pending.any()):
        u1, u2, u3 = uniform(), uniform(), uniform()
        z = torch.cos(math.pi * u1)
        w = (1.0 + r * z) / (r + z)
        y = kappa * (r - w)
        accept = (y * (2.0 - y) - u2 >= 0) | (torch.log(y / u2) + 1.0 - y >= 0)
        angle = torch.sign(u3 - 0.5) * torch.acos(w.clamp(-1.0, 1.0))
        out = torch.where(pending & accept, angle, out)
        pending = pending & ~accept
    normal = torch.randn(shape, generator=generator, dtype=torch.float64, device=device)
    out = torch.where(kappa > _NORMAL_LIMIT, normal / kappa.sqrt(), out)
    return out.to(dtype)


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
