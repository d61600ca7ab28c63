"""Rate of the two-BS mission under imperfect synchronisation (paper Sec. 5.6, Fig. 10).

Each UAV's carrier carries a residual phase error ``eps_i``, i.i.d. von Mises (Tikhonov) with
concentration ``gamma`` (paper Eq. 24-25). For a formation steered to its BS the gain becomes

    G(eps) = eta |sum_i I_i exp(j (Psi_i + eps_i)) exp(j k u_0 . r_i)|^2 / (I^T S(Psi + eps) I),

i.e. :func:`uavcb.physics.directivity` with the phases ``Psi + eps``, and the rate follows
(paper Eq. 2-3) at the leg's distance and elevation, as in the environment. For each method, leg
and gamma, ``draws`` error vectors give the Monte-Carlo mean rate with its 95 % confidence
interval (mean +- 1.96 s / sqrt(K)) and the 2.5-97.5 % spread of the draws. Beside it, the
closed form :func:`uavcb.physics.sync.expected_gain` gives the expected gain and the rate at
that gain. The rate is concave in the gain, so by Jensen ``E[rate] <= rate(E[gain])``; both are
reported. The same error draws (common random numbers) serve every method at a given gamma.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.optimize import brentq

from uavcb.experiments.patterns import MissionFormation, link_geometry
from uavcb.physics import array_gain, directivity, steering_phases, transmission_rate
from uavcb.physics.sync import expected_gain, mean_resultant_length, sample_von_mises

__all__ = [
    "PhaseErrorConfig",
    "PHASE_ERROR_PRESETS",
    "PhaseErrorStudy",
    "phase_error_study",
    "concentration_for_fraction",
]

Row = dict[str, float | int | str]
"""One table row: column name (with its unit) -> value."""

_DTYPE = torch.float64
_Z95 = 1.959963984540054
"""Two-sided 95 % normal quantile."""


def _log_grid(low: float, high: float, count: int) -> tuple[float, ...]:
    return tuple(float(g) for g in np.geomspace(low, high, count))


@dataclass(frozen=True, kw_only=True)
class PhaseErrorConfig:
    """Grid and Monte-Carlo budget of the phase-error study."""

    concentrations: tuple[float, ...] = field(default_factory=lambda: _log_grid(0.5, 100.0, 12))
    """Von Mises concentrations gamma (1 / phase-error variance) [1/rad^2], each > 0."""
    draws: int = 200
    """Monte-Carlo error vectors K per gamma."""
    seed: int = 0
    """Seed of the phase-error draws."""

    def __post_init__(self) -> None:
        if not self.concentrations:
            raise ValueError("concentrations must hold at least one value, got none")
        bad = [g for g in self.concentrations if not (math.isfinite(g) and g > 0)]
        if bad:
            raise ValueError(f"concentrations must be finite and > 0, got {bad[:3]}")
        if not (isinstance(self.draws, int) and self.draws >= 2):
            raise ValueError(f"draws must be an integer >= 2, got {self.draws!r}")


PHASE_ERROR_PRESETS: dict[str, PhaseErrorConfig] = {
    "tiny": PhaseErrorConfig(concentrations=_log_grid(0.5, 100.0, 4), draws=64),
    "quick": PhaseErrorConfig(),
    "paper": PhaseErrorConfig(concentrations=_log_grid(0.5, 100.0, 24), draws=2000),
}
"""Presets: ``tiny`` (tests), ``quick`` (12 gammas x 200 draws), ``paper`` (24 x 2000)."""


@dataclass(frozen=True, kw_only=True)
class PhaseErrorStudy:
    """Rates under phase errors, per method, leg and gamma (paper Fig. 10)."""

    rows: list[Row]
    """Columns: method, leg, bs_distance_m, gamma, rho (= I1/I0), rate_bps_perfect,
    rate_bps_mc_mean, rate_bps_mc_ci_low, rate_bps_mc_ci_high (95 % CI of the mean),
    rate_bps_mc_p2_5, rate_bps_mc_p97_5 (spread of the draws), gain_perfect, gain_mc_mean,
    gain_expected (closed form), rate_bps_at_expected_gain, rate_fraction_mc (MC mean rate /
    perfect rate)."""
    summary: list[Row]
    """Per method and leg: the perfect rate, the MC mean rate at the smallest and largest
    gamma (and as fractions of perfect), and the gammas at which the closed-form rate reaches
    90 % and 99 % of the perfect rate (gamma_90, gamma_99)."""
    draws: int
    """Monte-Carlo draws per gamma."""


def _rate(formation: MissionFormation, gain: torch.Tensor) -> torch.Tensor:
    """Rate [bit/s] of the formation's leg at ``gain`` (as :class:`uavcb.env.UVAAEnv`)."""
    scenario = formation.scenario
    link = link_geometry(formation.positions_m, formation.bs_position_m)
    return transmission_rate(
        link.distance_m.expand_as(gain),
        link.elevation_deg.expand_as(gain),
        gain * scenario.total_tx_power_w,
        **scenario.channel.rate_kwargs(),
    )


def _closed_form_gain(formation: MissionFormation, gamma: float) -> torch.Tensor:
    link = link_geometry(formation.positions_m, formation.bs_position_m)
    channel = formation.scenario.channel
    return expected_gain(
        formation.positions_m,
        formation.weights,
        link.theta_rad,
        link.phi_rad,
        channel.wavelength,
        gamma,
        channel.efficiency,
    )


def _perfect_gain(formation: MissionFormation) -> torch.Tensor:
    link = link_geometry(formation.positions_m, formation.bs_position_m)
    channel = formation.scenario.channel
    return array_gain(
        formation.positions_m,
        formation.weights,
        link.theta_rad,
        link.phi_rad,
        channel.wavelength,
        channel.efficiency,
    )


def concentration_for_fraction(
    formation: MissionFormation, fraction: float, bracket: tuple[float, float] = (1e-3, 1e9)
) -> float:
    """Smallest gamma at which the rate at the closed-form expected gain reaches ``fraction``
    of the perfectly synchronised rate (the rate grows with gamma; Brent on log gamma)."""
    perfect = float(_rate(formation, _perfect_gain(formation)))

    def excess(log_gamma: float) -> float:
        gain = _closed_form_gain(formation, math.exp(log_gamma))
        return float(_rate(formation, gain)) / perfect - fraction

    low, high = (math.log(b) for b in bracket)
    if excess(low) >= 0:
        return bracket[0]
    return math.exp(brentq(excess, low, high, xtol=1e-9))


def _study_one(formation: MissionFormation, gamma: float, errors: torch.Tensor) -> Row:
    """One row of ``formation`` at ``gamma`` with the errors ``[K, N]`` [rad]."""
    channel = formation.scenario.channel
    link = link_geometry(formation.positions_m, formation.bs_position_m)
    draws = errors.shape[0]
    phases = steering_phases(
        formation.positions_m, link.theta_rad, link.phi_rad, channel.wavelength
    )
    gain = channel.efficiency * directivity(
        formation.positions_m.expand(draws, -1, -1),
        formation.weights.expand(draws, -1),
        phases + errors,
        link.theta_rad.expand(draws),
        link.phi_rad.expand(draws),
        channel.wavelength,
    )
    rate = _rate(formation, gain)
    perfect_gain = _perfect_gain(formation)
    perfect_rate = float(_rate(formation, perfect_gain))
    expected = _closed_form_gain(formation, gamma)
    mean = float(rate.mean())
    half = _Z95 * float(rate.std()) / math.sqrt(draws)
    low, high = torch.quantile(rate, torch.tensor([0.025, 0.975], dtype=_DTYPE)).tolist()
    row: Row = {
        "method": formation.method,
        "leg": formation.leg,
        "bs_distance_m": float(link.distance_m),
        "gamma": gamma,
        "rho": float(mean_resultant_length(gamma)),
        "rate_bps_perfect": perfect_rate,
        "rate_bps_mc_mean": mean,
        "rate_bps_mc_ci_low": mean - half,
        "rate_bps_mc_ci_high": mean + half,
        "rate_bps_mc_p2_5": low,
        "rate_bps_mc_p97_5": high,
        "gain_perfect": float(perfect_gain),
        "gain_mc_mean": float(gain.mean()),
        "gain_expected": float(expected),
        "rate_bps_at_expected_gain": float(_rate(formation, expected)),
        "rate_fraction_mc": mean / perfect_rate,
    }
    return row


def phase_error_study(
    formations: Sequence[MissionFormation], config: PhaseErrorConfig | None = None
) -> PhaseErrorStudy:
    """Monte-Carlo and closed-form rates of every formation under phase errors.

    Args:
        formations: the formations to study (e.g. every leg of LAA, RAA and a trained policy,
            :func:`uavcb.experiments.patterns.mission_formations`); all with the same N.
        config: grid and budget (default :class:`PhaseErrorConfig`).

    Returns:
        :class:`PhaseErrorStudy`, rows ordered by method, leg, gamma.
    """
    config = config or PhaseErrorConfig()
    if not formations:
        raise ValueError("formations must hold at least one formation, got none")
    sizes = {int(f.weights.numel()) for f in formations}
    if len(sizes) != 1:
        raise ValueError(f"formations must all have the same number of UAVs, got {sorted(sizes)}")
    num_uavs = sizes.pop()
    errors = [
        sample_von_mises(
            gamma,
            (config.draws, num_uavs),
            generator=torch.Generator().manual_seed(config.seed * 1_000_003 + index),
        )
        for index, gamma in enumerate(config.concentrations)
    ]
    rows: list[Row] = []
    summary: list[Row] = []
    for formation in formations:
        own = [
            _study_one(formation, g, e) for g, e in zip(config.concentrations, errors, strict=True)
        ]
        rows += own
        perfect = float(own[0]["rate_bps_perfect"])
        summary.append(
            {
                "method": formation.method,
                "leg": formation.leg,
                "rate_bps_perfect": perfect,
                "gamma_min": own[0]["gamma"],
                "rate_bps_at_gamma_min": own[0]["rate_bps_mc_mean"],
                "fraction_at_gamma_min": own[0]["rate_fraction_mc"],
                "gamma_max": own[-1]["gamma"],
                "rate_bps_at_gamma_max": own[-1]["rate_bps_mc_mean"],
                "fraction_at_gamma_max": own[-1]["rate_fraction_mc"],
                "gamma_90": concentration_for_fraction(formation, 0.90),
                "gamma_99": concentration_for_fraction(formation, 0.99),
            }
        )
    return PhaseErrorStudy(rows=rows, summary=summary, draws=config.draws)
