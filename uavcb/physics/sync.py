"""Phase synchronisation of the UVAA: errors (paper Sec. 5.6, Eq. 24-25) and its energy (Sec. 6.2).

Residual phase errors are modelled as i.i.d. Tikhonov (von Mises) variables with zero mean and
concentration ``gamma`` (``Tikhonov_distribution``). The array factor toward the BS becomes
``AF = sum_i I_i exp(j eps_i)`` (``eq:array_factor_with_phase_error``), whose expected power is

    E|AF|^2 = sum I^2 + rho^2 ((sum I)^2 - sum I^2),   rho = E[cos eps] = I_1(gamma) / I_0(gamma).

Synchronisation itself (paper Sec. 6.2, ``fig:synchronization``):

* closed loop — iterative one-bit feedback (Mudumbai et al., IEEE Trans. Inf. Theory 2010;
  Mudumbai et al., IEEE Commun. Mag. 2009): every generation each UAV perturbs its phase at
  random, the BS measures the received power and broadcasts one bit (better or not); a better
  perturbation is kept, a worse one reverted (:func:`one_bit_feedback`);
* open loop — master-slave: one master UAV broadcasts a reference beacon that the N - 1 slaves
  receive (Quitin et al. 2012) (:func:`master_slave_energy`);
* the radio energy of both by the first-order model of Heinzelman et al. (2000):
  ``E_tx(k, d) = E_elec k + eps_amp k d^2``, ``E_rx(k) = E_elec k`` with ``E_elec = 50 nJ/bit``
  and ``eps_amp = 100 pJ/bit/m^2`` (:func:`radio_tx_energy`, :func:`radio_rx_energy`).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import torch
from torch import Tensor

from uavcb.physics.array import array_power_integral, pairwise_distances, steering_phases

__all__ = [
    "partially_coherent",
    "mean_resultant_length",
    "sample_von_mises",
    "expected_coherent_power",
    "expected_power_integral",
    "expected_gain",
    "gain_of_powers",
    "Perturbation",
    "FeedbackTrace",
    "one_bit_feedback",
    "coherent_power",
    "ELECTRONICS_J_PER_BIT",
    "AMPLIFIER_J_PER_BIT_M2",
    "radio_tx_energy",
    "radio_rx_energy",
    "ClosedLoopEnergy",
    "closed_loop_energy",
    "MasterSlaveEnergy",
    "master_slave_energy",
]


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


def partially_coherent(coherent: Tensor, incoherent: Tensor, factor: Tensor) -> Tensor:
    """``incoherent + factor (coherent - incoherent)``: a double sum over element pairs whose
    off-diagonal terms (``coherent - incoherent``) are each scaled by the same expected factor
    (``rho^2`` for i.i.d. phase errors: ``E cos(a + eps_m - eps_n) = rho^2 cos a``).

    Args:
        coherent: ``[...]`` the error-free double sum (e.g. ``(sum I)^2`` or ``I^T S_0 I``).
        incoherent: ``[...]`` its diagonal ``sum I^2``.
        factor: ``[...]`` or scalar tensor, the expected factor of every off-diagonal term.
    """
    return incoherent + factor * (coherent - incoherent)


def expected_coherent_power(weights: Tensor, concentration: Tensor | float) -> Tensor:
    """Closed-form ``E|sum_i I_i exp(j eps_i)|^2`` under i.i.d. von Mises phase errors.

    Args:
        weights: ``[..., N]`` excitation current weights.
        concentration: von Mises concentration ``gamma`` (scalar or ``[...]``).

    Returns:
        ``[...]`` expected ``|AF|^2`` toward the BS.
    """
    rho = mean_resultant_length(concentration).to(weights.dtype)
    return partially_coherent(
        weights.sum(dim=-1).square(), weights.square().sum(dim=-1), rho.square()
    )


def expected_power_integral(
    positions: Tensor,
    weights: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    concentration: Tensor | float,
) -> Tensor:
    """Closed-form ``E[I^T S I]`` of an array steered to (theta, phi) under phase errors.

    With phases ``Psi_i + eps_i`` the radiated-power matrix is
    ``S_mn = cos(Psi_m - Psi_n + eps_m - eps_n) sinc(k d_mn)`` (see
    :func:`uavcb.physics.array_power_integral`). The diagonal is 1 and, for m != n,
    ``E cos(a + eps_m - eps_n) = rho^2 cos(a)``, so

        E[I^T S I] = sum I^2 + rho^2 (I^T S_0 I - sum I^2),

    with ``S_0`` the error-free matrix.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        theta: ``[...]`` polar angle of the steering direction [rad].
        phi: ``[...]`` azimuth of the steering direction [rad].
        wavelength: carrier wavelength [m].
        concentration: von Mises concentration ``gamma`` (scalar or ``[...]``).

    Returns:
        ``[...]`` expected average radiation intensity ``E[U_0]``.
    """
    rho = mean_resultant_length(concentration).to(weights.dtype)
    phases = steering_phases(positions, theta, phi, wavelength)
    nominal = array_power_integral(positions, weights, phases, wavelength)
    return partially_coherent(nominal, weights.square().sum(dim=-1), rho.square())


def expected_gain(
    positions: Tensor,
    weights: Tensor,
    theta: Tensor,
    phi: Tensor,
    wavelength: float,
    concentration: Tensor | float,
    efficiency: float = 1.0,
) -> Tensor:
    """Array gain toward (theta, phi) under von Mises phase errors, in closed form.

    ``G_e = eta E|AF(u_0)|^2 / E[I^T S I]`` (:func:`expected_coherent_power` over
    :func:`expected_power_integral`): the ratio of the two exact expectations. It equals
    ``E[G]`` to second order in the fluctuation of ``I^T S I``, which is small for elements
    several wavelengths apart (``sinc(k d) <= 1 / (k d)``); at ``gamma -> inf`` it is
    :func:`uavcb.physics.array_gain`.

    Args:
        positions: ``[..., N, 3]`` element positions [m].
        weights: ``[..., N]`` excitation current weights.
        theta: ``[...]`` polar angle of the target [rad].
        phi: ``[...]`` azimuth of the target [rad].
        wavelength: carrier wavelength [m].
        concentration: von Mises concentration ``gamma`` (scalar or ``[...]``).
        efficiency: antenna array efficiency ``eta``.

    Returns:
        ``[...]`` linear gain; 0 where every weight is 0.
    """
    peak = expected_coherent_power(weights, concentration)
    average = expected_power_integral(positions, weights, theta, phi, wavelength, concentration)
    return gain_of_powers(peak, average, efficiency)


def gain_of_powers(peak: Tensor, average: Tensor, efficiency: float = 1.0) -> Tensor:
    """``eta peak / average``: the gain of an array radiating ``peak = |AF(u_0)|^2`` toward the
    target with average intensity ``average = I^T S I``; 0 where nothing radiates.

    Args:
        peak: ``[...]`` (expected) power toward the target.
        average: ``[...]`` (expected) average radiation intensity, same units.
        efficiency: antenna array efficiency ``eta``.
    """
    radiates = average > 0
    return efficiency * torch.where(radiates, peak / torch.where(radiates, average, 1.0), 0.0)


# ----------------------------------------------------------------------------- closed loop


def coherent_power(weights: Tensor, phases: Tensor) -> Tensor:
    """Received power ``|sum_i I_i exp(j phi_i)|^2`` of signals arriving with phases ``phi``.

    Args:
        weights: ``[..., N]`` amplitudes (excitation current weights).
        phases: ``[..., N]`` received phases [rad].

    Returns:
        ``[...]`` power, at most ``(sum I)^2`` (all phases equal).
    """
    real = (weights * torch.cos(phases)).sum(dim=-1)
    imag = (weights * torch.sin(phases)).sum(dim=-1)
    return real.square() + imag.square()


class FeedbackTrace(NamedTuple):
    """The course of an iterative one-bit feedback synchronisation."""

    power: Tensor
    """``[..., G + 1]`` received power after each generation (index 0: before the first)."""
    phases: Tensor
    """``[..., N]`` received phases at the end [rad]."""
    accepted: Tensor
    """``[..., G]`` bool: the BS's bit, True where the generation's perturbation was kept."""


Perturbation = Literal["uniform", "von_mises"]
"""Law of the per-generation phase perturbations of :func:`one_bit_feedback`."""

_DRAWS_PER_BLOCK = 1 << 17
"""Perturbations drawn at once by :func:`one_bit_feedback` (bounds memory, amortises the
von Mises rejection loop)."""


def one_bit_feedback(
    weights: Tensor,
    initial_phases: Tensor,
    generations: int,
    step_rad: float,
    perturbation: Perturbation = "uniform",
    generator: torch.Generator | None = None,
) -> FeedbackTrace:
    """Iterative one-bit feedback phase synchronisation (Mudumbai et al. 2010), batched.

    Each generation every UAV adds an independent random perturbation ``delta_i`` to its phase;
    the BS measures the received power ``|sum_i I_i exp(j phi_i)|^2`` (:func:`coherent_power`)
    and broadcasts one bit: 1 if it is higher than the best so far, else 0. On 1 the UAVs keep
    the perturbation, on 0 they revert it. The kept power never decreases, and it converges to
    the coherent sum ``(sum I)^2`` almost surely.

    ``delta_i`` is uniform on ``[-step, step]`` (``"uniform"``) or von Mises with concentration
    ``3 / step^2`` (``"von_mises"``: the same variance ``step^2 / 3`` for small steps).

    Args:
        weights: ``[..., N]`` amplitudes of the UAV signals at the BS.
        initial_phases: ``[..., N]`` received phases before synchronisation [rad]; leading
            dimensions are independent runs (e.g. Monte-Carlo draws).
        generations: number of feedback generations G >= 0.
        step_rad: perturbation size ``step`` [rad], > 0.
        perturbation: ``"uniform"`` or ``"von_mises"``.
        generator: torch random generator (seeded reproducibility).

    Returns:
        :class:`FeedbackTrace`.
    """
    if not (isinstance(generations, int) and generations >= 0):
        raise ValueError(f"generations must be an integer >= 0, got {generations!r}")
    if not (math.isfinite(step_rad) and step_rad > 0):
        raise ValueError(f"step_rad must be finite and > 0, got {step_rad!r}")
    if perturbation not in ("uniform", "von_mises"):
        raise ValueError(f"perturbation must be 'uniform' or 'von_mises', got {perturbation!r}")
    shape = tuple(initial_phases.shape)
    dtype, device = initial_phases.dtype, initial_phases.device
    weights = weights.to(dtype).expand(shape)

    def draw(count: int) -> Tensor:
        """Perturbations of ``count`` generations at once: ``[count, ..., N]``."""
        block = (count, *shape)
        if perturbation == "uniform":
            unit = torch.rand(block, generator=generator, dtype=dtype, device=device)
            return step_rad * (2.0 * unit - 1.0)
        return sample_von_mises(3.0 / step_rad**2, block, generator, dtype, device)

    phases = initial_phases.clone()
    power = coherent_power(weights, phases)
    history = torch.empty((*shape[:-1], generations + 1), dtype=dtype, device=device)
    accepted = torch.empty((*shape[:-1], generations), dtype=torch.bool, device=device)
    history[..., 0] = power
    per_block = max(1, _DRAWS_PER_BLOCK // max(1, math.prod(shape)))
    deltas = draw(0)
    for generation in range(generations):
        if generation % per_block == 0:
            deltas = draw(min(per_block, generations - generation))
        delta = deltas[generation % per_block]
        trial = torch.remainder(phases + delta + math.pi, 2.0 * math.pi) - math.pi
        trial_power = coherent_power(weights, trial)
        better = trial_power > power
        phases = torch.where(better.unsqueeze(-1), trial, phases)
        power = torch.where(better, trial_power, power)
        history[..., generation + 1] = power
        accepted[..., generation] = better
    return FeedbackTrace(history, phases, accepted)


# ----------------------------------------------------------------------------- radio energy

ELECTRONICS_J_PER_BIT = 50e-9
"""First-order radio model: electronics energy E_elec per bit, sent or received [J/bit]
(Heinzelman, Chandrakasan & Balakrishnan, HICSS 2000)."""
AMPLIFIER_J_PER_BIT_M2 = 100e-12
"""First-order radio model: transmit amplifier energy eps_amp per bit and square metre
[J/bit/m^2] (same source; free-space d^2 loss)."""


def _as_tensor(value: Tensor | float) -> Tensor:
    """``value`` itself if a tensor, else a float64 scalar tensor."""
    return value if isinstance(value, Tensor) else torch.tensor(float(value), dtype=torch.float64)


def radio_tx_energy(
    bits: Tensor | float,
    distance_m: Tensor | float,
    electronics_j_per_bit: float = ELECTRONICS_J_PER_BIT,
    amplifier_j_per_bit_m2: float = AMPLIFIER_J_PER_BIT_M2,
) -> Tensor:
    """Energy to send ``k`` bits over ``d`` metres: ``E_tx = E_elec k + eps_amp k d^2`` [J].

    Args:
        bits: ``[...]`` message size k [bit].
        distance_m: ``[...]`` link distance d [m] (broadcast: the farthest receiver).
        electronics_j_per_bit: E_elec [J/bit].
        amplifier_j_per_bit_m2: eps_amp [J/bit/m^2].

    Returns:
        ``[...]`` energy [J], float64 unless a tensor argument says otherwise.
    """
    k = _as_tensor(bits)
    d = _as_tensor(distance_m)
    return electronics_j_per_bit * k + amplifier_j_per_bit_m2 * k * d.square()


def radio_rx_energy(
    bits: Tensor | float, electronics_j_per_bit: float = ELECTRONICS_J_PER_BIT
) -> Tensor:
    """Energy to receive ``k`` bits: ``E_rx = E_elec k`` [J].

    Args:
        bits: ``[...]`` message size k [bit].
        electronics_j_per_bit: E_elec [J/bit].

    Returns:
        ``[...]`` energy [J].
    """
    return electronics_j_per_bit * _as_tensor(bits)


class ClosedLoopEnergy(NamedTuple):
    """Energy of one generation of one-bit feedback synchronisation [J], by component."""

    uav_pilot_j: Tensor
    """``[...]`` all N UAVs send their (beamformed) pilot: N (E_elec k_p + P_i k_p / B)."""
    uav_feedback_rx_j: Tensor
    """``[...]`` all N UAVs receive the BS's feedback frame: N E_rx(k_fb)."""
    bs_feedback_tx_j: Tensor
    """``[...]`` the BS broadcasts the feedback frame over the BS distance: E_tx(k_fb, d_BS)."""

    @property
    def uav_j(self) -> Tensor:
        """``[...]`` energy spent by the UAVs (pilot + feedback reception) [J]."""
        return self.uav_pilot_j + self.uav_feedback_rx_j

    @property
    def link_j(self) -> Tensor:
        """``[...]`` UAVs and BS together [J]."""
        return self.uav_j + self.bs_feedback_tx_j


def closed_loop_energy(
    num_uavs: int,
    bs_distance_m: Tensor | float,
    feedback_bits: float,
    pilot_bits: float,
    pilot_power_w: float,
    bandwidth_hz: float,
    electronics_j_per_bit: float = ELECTRONICS_J_PER_BIT,
    amplifier_j_per_bit_m2: float = AMPLIFIER_J_PER_BIT_M2,
) -> ClosedLoopEnergy:
    """Energy of one generation of one-bit feedback (:func:`one_bit_feedback`) [J].

    Per generation the N UAVs transmit a pilot of ``k_p`` bits at their own radio power
    ``P_i`` for ``k_p / B`` seconds (plus the electronics ``E_elec k_p``), the BS broadcasts a
    feedback frame of ``k_fb`` bits over the BS distance (first-order model ``E_tx``) and every
    UAV receives it (``E_rx``).

    Args:
        num_uavs: N.
        bs_distance_m: ``[...]`` UAV-BS distance [m].
        feedback_bits: feedback frame size k_fb [bit] (one payload bit plus framing).
        pilot_bits: pilot length k_p [bit].
        pilot_power_w: transmit power of one UAV P_i [W].
        bandwidth_hz: symbol rate of the pilot, B [Hz] (one bit per symbol).
        electronics_j_per_bit: E_elec [J/bit].
        amplifier_j_per_bit_m2: eps_amp [J/bit/m^2].

    Returns:
        :class:`ClosedLoopEnergy`.
    """
    distance = torch.as_tensor(bs_distance_m, dtype=torch.float64)
    pilot = num_uavs * (
        electronics_j_per_bit * pilot_bits + pilot_power_w * pilot_bits / bandwidth_hz
    )
    feedback_rx = num_uavs * radio_rx_energy(feedback_bits, electronics_j_per_bit)
    feedback_tx = radio_tx_energy(
        feedback_bits, distance, electronics_j_per_bit, amplifier_j_per_bit_m2
    )
    return ClosedLoopEnergy(
        torch.full_like(distance, pilot), feedback_rx.expand_as(distance), feedback_tx
    )


class MasterSlaveEnergy(NamedTuple):
    """Energy of one master-slave (open-loop) synchronisation round [J]."""

    master_tx_j: Tensor
    """``[...]`` the master broadcasts the beacon to its farthest slave: E_tx(k_b, d_max)."""
    slaves_rx_j: Tensor
    """``[...]`` the N - 1 slaves receive it: (N - 1) E_rx(k_b)."""
    master: Tensor
    """``[...]`` int64 index of the master UAV."""
    range_m: Tensor
    """``[...]`` broadcast range d_max: distance from the master to its farthest slave [m]."""

    @property
    def total_j(self) -> Tensor:
        """``[...]`` energy of the round (all UAVs) [J]."""
        return self.master_tx_j + self.slaves_rx_j


def master_slave_energy(
    positions: Tensor,
    beacon_bits: float,
    electronics_j_per_bit: float = ELECTRONICS_J_PER_BIT,
    amplifier_j_per_bit_m2: float = AMPLIFIER_J_PER_BIT_M2,
) -> MasterSlaveEnergy:
    """Energy of one open-loop master-slave round (Quitin et al. 2012) [J].

    The master is the UAV whose farthest slave is nearest (the 1-centre of the formation), so
    that its broadcast range ``d_max`` is smallest; it sends one beacon of ``k_b`` bits, which
    the N - 1 slaves receive.

    Args:
        positions: ``[..., N, 3]`` UAV positions [m].
        beacon_bits: beacon frame size k_b [bit].
        electronics_j_per_bit: E_elec [J/bit].
        amplifier_j_per_bit_m2: eps_amp [J/bit/m^2].

    Returns:
        :class:`MasterSlaveEnergy`.
    """
    farthest = pairwise_distances(positions).amax(dim=-1)  # [..., N]
    range_m, master = farthest.min(dim=-1)
    num_slaves = positions.shape[-2] - 1
    range_m = range_m.to(torch.float64)
    tx = radio_tx_energy(beacon_bits, range_m, electronics_j_per_bit, amplifier_j_per_bit_m2)
    rx = num_slaves * radio_rx_energy(beacon_bits, electronics_j_per_bit)
    return MasterSlaveEnergy(tx, rx.expand_as(tx), master, range_m)
