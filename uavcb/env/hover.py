"""The hover error where outcomes are computed: sampled in the env, expected in evaluation.

Every UAV reaches its target and hovers there with an i.i.d. Gaussian error
``delta_n ~ N(0, sigma^2 I_3)`` per axis (``Scenario.position_error_std_m``, the phases
synchronised as ``Scenario.position_sync``; :mod:`uavcb.physics.position`). The flight (energy,
time) and the formation's geometry (separations, distances of the reward) stay at the nominal
targets: the error is zero-mean and only the array's coherence sees it. Its gain is

* ``sampled`` (training, :attr:`~uavcb.env.core.EnvConfig.hover_error`): the exact gain of one
  draw of the erring array, from the env's ``torch.Generator``: ``open`` loop, the phases steered
  from the nominal positions (:func:`~uavcb.physics.directivity` of the true positions);
  ``closed`` loop, re-aligned from the true ones (:func:`~uavcb.physics.array_gain` of the true
  positions); the BS direction is the nominal one;
* ``expected`` (evaluation, the references): its closed form
  :func:`~uavcb.physics.position.expected_gain_position`.

The reward is linear in the gain (``w_1 G / N``, paper Eq. 14), so it moves by
``w_1 (G' - G) / N``; the rate is the rate at ``G'``, ``B log2(1 + snr G' / G)`` with the nominal
``snr = 2^(R / B) - 1`` (:func:`with_gain`, for the expected gain an upper bound of the expected
rate, by Jensen). At ``sigma = 0`` nothing is drawn and nothing changes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from uavcb.physics.array import array_gain, directivity, steering_phases
from uavcb.physics.position import SyncLoop, expected_gain_position
from uavcb.scenario import Scenario

__all__ = ["HOVER_ERRORS", "Outcome", "hover_gain", "with_gain"]

HOVER_ERRORS: tuple[str, ...] = ("sampled", "expected")
"""How the env scores the hover error: one draw per task, or the closed-form expectation."""


class Outcome(NamedTuple):
    """Reward, rate and gain of B tasks at one gain."""

    reward: Tensor
    """``[B]`` or ``[B, N]`` reward (per task or per agent)."""
    rate_bps: Tensor
    """``[B]`` rate [bit/s]."""
    gain: Tensor
    """``[B]`` linear array gain."""


def hover_gain(
    positions_m: Tensor,
    weights: Tensor,
    theta_rad: Tensor,
    phi_rad: Tensor,
    scenario: Scenario,
    mode: str,
    generator: torch.Generator | None = None,
) -> Tensor:
    """``[B]`` array gain of formations toward their BS under the scenario's hover error.

    Args:
        positions_m: ``[B, N, 3]`` nominal hover positions [m].
        weights: ``[B, N]`` excitation weights.
        theta_rad: ``[B]`` polar angle of the BS from the nominal origin [rad].
        phi_rad: ``[B]`` azimuth of the BS from the nominal origin [rad].
        scenario: its ``position_error_std_m``, ``position_sync`` and channel.
        mode: ``sampled`` (one draw per UAV from ``generator``) or ``expected`` (closed form).
        generator: the env's generator (``sampled`` only).
    """
    std, sync = scenario.position_error_std_m, scenario.position_sync
    wavelength, efficiency = scenario.channel.wavelength, scenario.channel.efficiency
    if mode == "expected":
        loop: SyncLoop = "open" if sync == "open" else "closed"
        return expected_gain_position(
            positions_m, weights, theta_rad, phi_rad, wavelength, std, loop, efficiency
        )
    noise = torch.randn(
        positions_m.shape, generator=generator, dtype=positions_m.dtype, device=positions_m.device
    )
    true = positions_m + std * noise
    if sync == "closed":
        return array_gain(true, weights, theta_rad, phi_rad, wavelength, efficiency)
    phases = steering_phases(positions_m, theta_rad, phi_rad, wavelength)
    return efficiency * directivity(true, weights, phases, theta_rad, phi_rad, wavelength)


def with_gain(
    outcome: Outcome,
    gain: Tensor,
    transmission_weight: float | Tensor,
    num_agents: int,
    bandwidth_hz: float,
) -> Outcome:
    """``outcome`` (at its nominal gain ``G``) at another gain ``G' = gain`` (module docstring).

    Args:
        outcome: nominal reward ``[B]`` (the mean over agents) or ``[B, N]`` (per agent), rate
            ``[B]`` [bit/s], gain ``[B]``.
        gain: ``[B]`` the other gain ``G'``.
        transmission_weight: ``w_1`` of the reward, or ``[B]`` each task's.
        num_agents: N.
        bandwidth_hz: the channel's bandwidth B [Hz].
    """
    shift = transmission_weight * (gain - outcome.gain) / num_agents
    snr_per_gain = torch.expm1(outcome.rate_bps / bandwidth_hz * math.log(2.0)) / (
        outcome.gain.clamp_min(torch.finfo(outcome.gain.dtype).tiny)
    )
    return Outcome(
        outcome.reward + (shift.unsqueeze(-1) if outcome.reward.ndim > 1 else shift),
        bandwidth_hz * torch.log2(1.0 + snr_per_gain * gain),
        gain,
    )
