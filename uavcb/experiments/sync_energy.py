"""Energy of synchronising the UVAA's carriers (paper Sec. 6.2, Fig. 11).

Closed loop — iterative one-bit feedback (:func:`uavcb.physics.sync.one_bit_feedback`,
Mudumbai et al. 2010): starting from independent uniform phases, each generation every UAV
perturbs its phase (uniform on +-step, or von Mises of the same variance), the BS measures the
received power and broadcasts one bit. The convergence of the received power, normalised to
the coherent sum ``(sum I)^2``, is averaged over Monte-Carlo runs (mean and 5-95 % band).

Open loop — master-slave (Quitin et al. 2012): per round one master beacon, received by the
N - 1 slaves (:func:`uavcb.physics.sync.master_slave_energy`); one round per generation
(periodic re-synchronisation, the x axis of the paper's Fig. 11(b)).

Energy by the first-order radio model of Heinzelman et al. (2000), ``E_elec = 50 nJ/bit``,
``eps_amp = 100 pJ/bit/m^2`` (:mod:`uavcb.physics.sync`). Message sizes (choices, documented
in ``docs/reproduction.md``): the one-bit feedback travels in an IEEE 802.15.4 acknowledgement
frame of 11 bytes = 88 bits (PHY preamble 4 + SFD 1 + length 1, MAC frame control 2 +
sequence 1 + FCS 2); the pilot the UAVs send each generation has the same 88 bits, sent at the
UAV's own 0.1 W for 88 / B seconds; the master's beacon is an 802.15.4 data frame of 23 bytes
= 184 bits (6 PHY + 7 MAC header + 8 payload, a 64-bit phase/time reference, + 2 FCS). The
feedback is sent over each leg's BS distance, the beacon over the formation's largest
master-slave distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from uavcb.experiments.patterns import MissionFormation, link_geometry
from uavcb.physics.sync import (
    Perturbation,
    closed_loop_energy,
    master_slave_energy,
    one_bit_feedback,
)

__all__ = [
    "SyncEnergyConfig",
    "SYNC_ENERGY_PRESETS",
    "SyncEnergyStudy",
    "sync_energy_study",
    "CONVERGENCE_LEVELS",
]

Row = dict[str, float | int | str]
"""One table row: column name (with its unit) -> value."""

_DTYPE = torch.float64
CONVERGENCE_LEVELS = (0.90, 0.95, 0.98)
"""Fractions of the coherent power whose first-passage generation (of the mean) is reported."""
ENERGY_BUDGET_J = 1.0
"""The paper's bound on synchronisation energy [J]."""


@dataclass(frozen=True, kw_only=True)
class SyncEnergyConfig:
    """Budget and radio parameters of the synchronisation-energy study."""

    runs: int = 200
    """Monte-Carlo runs of the one-bit feedback loop (independent initial phases)."""
    generations: int = 1000
    """Feedback generations simulated (and energy rows)."""
    energy_generations: int = 100
    """The paper's horizon: energies are summarised at this generation."""
    step_rad: float = 0.2
    """Perturbation size: uniform on [-step, step] (von Mises of equal variance) [rad]."""
    perturbations: tuple[Perturbation, ...] = ("uniform", "von_mises")
    """Perturbation laws simulated."""
    feedback_bits: int = 88
    """Feedback frame: 1 payload bit in an 802.15.4 ACK frame (11 bytes) [bit]."""
    pilot_bits: int = 88
    """Pilot each UAV sends per generation [bit]."""
    beacon_bits: int = 184
    """Master beacon: an 802.15.4 data frame with a 64-bit reference (23 bytes) [bit]."""
    seed: int = 0
    """Seed of the initial phases and perturbations."""

    def __post_init__(self) -> None:
        for name in ("runs", "generations", "energy_generations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.energy_generations > self.generations:
            raise ValueError(
                f"energy_generations must be <= generations ({self.generations}), "
                f"got {self.energy_generations}"
            )
        if not (math.isfinite(self.step_rad) and self.step_rad > 0):
            raise ValueError(f"step_rad must be finite and > 0, got {self.step_rad!r}")
        if not self.perturbations or any(
            p not in ("uniform", "von_mises") for p in self.perturbations
        ):
            raise ValueError(
                f"perturbations must be 'uniform' and/or 'von_mises', got {self.perturbations!r}"
            )
        for name in ("feedback_bits", "pilot_bits", "beacon_bits"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


SYNC_ENERGY_PRESETS: dict[str, SyncEnergyConfig] = {
    "tiny": SyncEnergyConfig(runs=8, generations=300, perturbations=("uniform",)),
    "quick": SyncEnergyConfig(),
    "paper": SyncEnergyConfig(runs=1000, generations=3000),
}
"""Presets: ``tiny`` (tests), ``quick`` (200 runs x 1000 generations), ``paper`` (1000 x 3000)."""


@dataclass(frozen=True, kw_only=True)
class SyncEnergyStudy:
    """Convergence and energy of closed- and open-loop synchronisation (paper Fig. 11)."""

    convergence: list[Row]
    """One row per generation 0..G: generation and, per perturbation law p,
    ``power_norm_mean_<p>``, ``power_norm_p05_<p>``, ``power_norm_p95_<p>`` (received power
    / (sum I)^2 over the runs) and ``accept_rate_<p>`` (fraction of kept perturbations)."""
    energy: list[Row]
    """One row per leg and generation 1..G: leg, bs_distance_m, generation, and per
    generation / cumulative [J]: ``closed_uav_j`` (pilot + feedback reception, the UAVs),
    ``closed_bs_j`` (the BS's feedback transmission), ``open_j`` (beacon round), and
    ``*_cum_j``."""
    summary: list[Row]
    """Per leg: energies per generation, at ``energy_generations`` and at the generation where
    the mean power first reaches 95 % of coherent (uniform law), against the 1 J bound."""
    generations_to: dict[str, dict[float, int]]
    """Per perturbation law: first generation at which the mean normalised power reaches each
    :data:`CONVERGENCE_LEVELS` (-1: not within the simulated generations)."""
    num_uavs: int
    """N."""
    method: str
    """The formation's method (beacon distances)."""


def _first_reaching(mean: torch.Tensor, level: float) -> int:
    hits = (mean >= level).nonzero()
    return int(hits[0]) if hits.numel() else -1


def sync_energy_study(
    formations: Sequence[MissionFormation], config: SyncEnergyConfig | None = None
) -> SyncEnergyStudy:
    """Convergence of one-bit feedback and the energies of both synchronisation schemes.

    Args:
        formations: the formation of each mission leg (:func:`mission_formations`); the
            feedback distance and the beacon range come from each, the weights of the
            convergence from the first.
        config: budget and message sizes (default :class:`SyncEnergyConfig`).

    Returns:
        :class:`SyncEnergyStudy`.
    """
    config = config or SyncEnergyConfig()
    if not formations:
        raise ValueError("formations must hold at least one formation, got none")
    weights = formations[0].weights.to(_DTYPE)
    num_uavs = int(weights.numel())
    coherent = float(weights.sum()) ** 2
    generator = torch.Generator().manual_seed(config.seed)
    initial = 2.0 * torch.rand(config.runs, num_uavs, generator=generator, dtype=_DTYPE) - 1.0
    initial = initial * math.pi
    convergence: list[Row] = [{"generation": g} for g in range(config.generations + 1)]
    generations_to: dict[str, dict[float, int]] = {}
    levels = torch.tensor([0.05, 0.95], dtype=_DTYPE)
    for law in config.perturbations:
        trace = one_bit_feedback(
            weights, initial, config.generations, config.step_rad, law, generator
        )
        normalised = trace.power / coherent  # [R, G + 1]
        mean = normalised.mean(dim=0)
        low, high = torch.quantile(normalised, levels, dim=0)
        accept = torch.cat((torch.zeros(1, dtype=_DTYPE), trace.accepted.to(_DTYPE).mean(0)))
        for g, row in enumerate(convergence):
            row[f"power_norm_mean_{law}"] = float(mean[g])
            row[f"power_norm_p05_{law}"] = float(low[g])
            row[f"power_norm_p95_{law}"] = float(high[g])
            row[f"accept_rate_{law}"] = float(accept[g])
        generations_to[law] = {level: _first_reaching(mean, level) for level in CONVERGENCE_LEVELS}
    reference_law = config.perturbations[0]
    converged = generations_to[reference_law][0.95]
    energy: list[Row] = []
    summary: list[Row] = []
    scenario = formations[0].scenario
    for formation in formations:
        distance = float(link_geometry(formation.positions_m, formation.bs_position_m).distance_m)
        closed = closed_loop_energy(
            num_uavs,
            distance,
            config.feedback_bits,
            config.pilot_bits,
            scenario.channel.tx_power_per_uav_w,
            scenario.channel.bandwidth_hz,
        )
        beacon = master_slave_energy(formation.positions_m.to(_DTYPE), config.beacon_bits)
        per_generation = {
            "closed_uav_j": float(closed.uav_j),
            "closed_bs_j": float(closed.bs_feedback_tx_j),
            "open_j": float(beacon.total_j),
        }
        for g in range(1, config.generations + 1):
            row: Row = {"leg": formation.leg, "bs_distance_m": distance, "generation": g}
            for name, value in per_generation.items():
                row[name] = value
                row[name.replace("_j", "_cum_j")] = value * g
            energy.append(row)
        entry: Row = {
            "leg": formation.leg,
            "bs_distance_m": distance,
            "beacon_range_m": float(beacon.range_m),
            "closed_uav_pilot_j_per_gen": float(closed.uav_pilot_j),
            "closed_uav_feedback_rx_j_per_gen": float(closed.uav_feedback_rx_j),
            **{f"{name}_per_gen": value for name, value in per_generation.items()},
            "generations_paper": config.energy_generations,
            **{
                f"{name.removesuffix('_j')}_cum_j_paper": value * config.energy_generations
                for name, value in per_generation.items()
            },
            "generations_95": converged,
            **{
                f"{name.removesuffix('_j')}_cum_j_95": (value * converged if converged > 0 else -1)
                for name, value in per_generation.items()
            },
        }
        summary.append(entry)
    return SyncEnergyStudy(
        convergence=convergence,
        energy=energy,
        summary=summary,
        generations_to=generations_to,
        num_uavs=num_uavs,
        method=formations[0].method,
    )
