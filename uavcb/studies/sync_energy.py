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
from pathlib import Path
from typing import cast

import torch

from uavcb.env.missions import MISSIONS, PAPER_MISSION
from uavcb.evaluate import MissionFormation, link_geometry, mission_formations
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.physics.sync import (
    Perturbation,
    closed_loop_energy,
    master_slave_energy,
    one_bit_feedback,
)
from uavcb.plotting import (
    LINESTYLES,
    PALETTE,
    Rows,
    column,
    gridded,
    new_figure,
    save_figure,
    save_table_csv,
)
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_choice

__all__ = [
    "SyncEnergyConfig",
    "SYNC_ENERGY_PRESETS",
    "SyncEnergyResult",
    "sync_energy_study",
    "CONVERGENCE_LEVELS",
]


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
    perturbations: tuple[str, ...] = ("uniform", "von_mises")
    """Perturbation laws simulated."""
    feedback_bits: int = 88
    """Feedback frame: 1 payload bit in an 802.15.4 ACK frame (11 bytes) [bit]."""
    pilot_bits: int = 88
    """Pilot each UAV sends per generation [bit]."""
    beacon_bits: int = 184
    """Master beacon: an 802.15.4 data frame with a 64-bit reference (23 bytes) [bit]."""
    seed: int = 0
    """Seed of the initial phases and perturbations."""
    formation: str = "laa"
    """Whose mission formation sets the distances: ``laa``, ``raa`` or a run directory."""
    mission: str = PAPER_MISSION.name
    """The mission whose legs are studied."""

    def __post_init__(self) -> None:
        check_choice(self, "mission", MISSIONS)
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
class SyncEnergyResult:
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
    config: SyncEnergyConfig
    """The config it ran with."""


def _first_reaching(mean: torch.Tensor, level: float) -> int:
    hits = (mean >= level).nonzero()
    return int(hits[0]) if hits.numel() else -1


def sync_energy_study(
    formations: Sequence[MissionFormation], config: SyncEnergyConfig | None = None
) -> SyncEnergyResult:
    """Convergence of one-bit feedback and the energies of both synchronisation schemes.

    Args:
        formations: the formation of each mission leg (:func:`mission_formations`); the
            feedback distance and the beacon range come from each, the weights of the
            convergence from the first.
        config: budget and message sizes (default :class:`SyncEnergyConfig`).

    Returns:
        :class:`SyncEnergyResult`.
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
            weights,
            initial,
            config.generations,
            config.step_rad,
            cast(Perturbation, law),
            generator,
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
            per_leg: Row = {"leg": formation.leg, "bs_distance_m": distance, "generation": g}
            for name, value in per_generation.items():
                per_leg[name] = value
                per_leg[name.replace("_j", "_cum_j")] = value * g
            energy.append(per_leg)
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
    return SyncEnergyResult(
        convergence=convergence,
        energy=energy,
        summary=summary,
        generations_to=generations_to,
        num_uavs=num_uavs,
        method=formations[0].method,
        config=config,
    )


# ----------------------------------------------------------------------------- figures


def plot_sync_energy(
    energy_rows: Rows,
    convergence_rows: Rows,
    png_path: str | Path,
    *,
    num_uavs: int,
    paper_generations: int = 100,
    converged_generation: int = -1,
    budget_j: float = 1.0,
    title: str | None = None,
) -> tuple[Path, Path, Path]:
    """Energy of closed- and open-loop synchronisation, and the closed loop's convergence
    (paper Fig. 11).

    Args:
        energy_rows: columns ``leg``, ``bs_distance_m``, ``generation``, ``closed_uav_cum_j``,
            ``closed_bs_cum_j``, ``open_cum_j`` (and per-generation values).
        convergence_rows: columns ``generation`` and, per perturbation law p,
            ``power_norm_mean_<p>``, ``power_norm_p05_<p>``, ``power_norm_p95_<p>``.
        png_path: where to save the PNG; the energy CSV goes beside it, the convergence CSV
            as ``<stem>_convergence.csv``.
        num_uavs: N (titles).
        paper_generations: the paper's generation count, marked.
        converged_generation: generation where the mean power reaches 95 % (marked if > 0).
        budget_j: the energy bound to draw [J].
        title: figure title.

    Returns:
        ``(png_path, energy_csv_path, convergence_csv_path)``.
    """
    figure = new_figure(15.0, 4.6)
    closed, opened, converging = (gridded(axes) for axes in figure.subplots(1, 3))
    legs = list(dict.fromkeys(int(row["leg"]) for row in energy_rows))
    per_leg = {leg: [row for row in energy_rows if int(row["leg"]) == leg] for leg in legs}
    series = (
        (closed, "closed_bs_cum_j", PALETTE[1], "BS sends the feedback"),
        (closed, "closed_uav_cum_j", PALETTE[0], "UAVs: pilots + feedback reception"),
        (opened, "open_cum_j", PALETTE[2], f"master beacon + {num_uavs - 1} slaves receive"),
    )
    for axes, key, color, what in series:
        curves: dict[tuple[float, ...], list[int]] = {}
        for leg, own in per_leg.items():  # legs with equal energies share one curve
            curves.setdefault(tuple(column(own, key)), []).append(leg)
        for index, (values, shared) in enumerate(curves.items()):
            own = per_leg[shared[0]]
            where = ", ".join(
                f"{float(per_leg[leg][0]['bs_distance_m']) / 1e3:.2f} km" for leg in shared
            )
            names = (
                "legs " + " & ".join(map(str, shared)) if len(shared) > 1 else f"leg {shared[0]}"
            )
            axes.plot(
                column(own, "generation"),
                values,
                color=color,
                linestyle=LINESTYLES[index % len(LINESTYLES)],
                linewidth=1.8,
                label=f"{what}, {names}" + (f" ({where})" if key == "closed_bs_cum_j" else ""),
            )
    for axes, name in (
        (closed, "(a) Closed loop: one-bit feedback"),
        (opened, "(b) Open loop: master-slave"),
    ):
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.axhline(
            budget_j, color="black", linewidth=1.6, label=f"{budget_j:g} J (paper's bound)"
        )
        axes.axvline(
            paper_generations,
            color="0.35",
            linewidth=1.0,
            linestyle="-.",
            label=f"{paper_generations} generations (paper)",
        )
        if converged_generation > 0:
            axes.axvline(
                converged_generation,
                color="0.35",
                linewidth=1.0,
                linestyle=":",
                label=f"95 % coherent ({converged_generation} gen.)",
            )
        axes.set_xlabel("Generation (feedback iterations / beacon rounds)")
        axes.set_ylabel("Cumulative energy (J)")
        axes.set_title(name, fontsize=10)
        axes.legend(
            loc="upper left" if axes is closed else "lower right", fontsize=7.5, framealpha=0.9
        )
    laws = [
        key.removeprefix("power_norm_mean_")
        for key in convergence_rows[0]
        if key.startswith("power_norm_mean_")
    ]
    generation = column(convergence_rows, "generation")
    for index, law in enumerate(laws):
        color = PALETTE[(index + 3) % len(PALETTE)]
        converging.fill_between(
            generation,
            column(convergence_rows, f"power_norm_p05_{law}"),
            column(convergence_rows, f"power_norm_p95_{law}"),
            color=color,
            alpha=0.18,
            linewidth=0,
        )
        converging.plot(
            generation,
            column(convergence_rows, f"power_norm_mean_{law}"),
            color=color,
            linestyle=LINESTYLES[index % len(LINESTYLES)],
            linewidth=3.0 if index == 0 else 1.6,
            label=f"{law.replace('_', ' ')} perturbation: mean (band 5-95 %)",
        )
    converging.axhline(
        1.0, color="0.2", linewidth=1.0, linestyle="--", label=r"coherent sum $(\sum I)^2$"
    )
    converging.axhline(
        1.0 / num_uavs, color="0.5", linewidth=1.0, linestyle=":", label=r"random phases $\sum I^2$"
    )
    converging.axvline(paper_generations, color="0.35", linewidth=1.0, linestyle="-.")
    if converged_generation > 0:
        converging.axvline(converged_generation, color="0.35", linewidth=1.0, linestyle=":")
    converging.set_xscale("log")
    converging.set_xlim(1, generation[-1])
    converging.set_ylim(0.0, 1.05)
    converging.set_xlabel("Generation (generation 0: random phases, not shown)")
    converging.set_ylabel(r"Received power / $(\sum I)^2$")
    converging.set_title(f"(c) One-bit feedback convergence, N = {num_uavs}", fontsize=10)
    converging.legend(loc="upper left", fontsize=7.5, framealpha=0.9)
    if title:
        figure.suptitle(title, fontsize=10.5)
    png, energy_csv = save_figure(figure, energy_rows, png_path)
    convergence_csv = save_table_csv(convergence_rows, png.with_name(f"{png.stem}_convergence.csv"))
    return png, energy_csv, convergence_csv


# ----------------------------------------------------------------------------- the study


_SUMMARY_COLUMNS = (
    Column("leg", "leg"),
    Column("BS dist. (km)", "bs_distance_m", 1e-3, ".3f"),
    Column("beacon range (m)", "beacon_range_m", 1.0, ".2f"),
    Column("UAVs closed (J/gen)", "closed_uav_j_per_gen", 1.0, ".3e"),
    Column("BS closed (J/gen)", "closed_bs_j_per_gen", 1.0, ".3e"),
    Column("open (J/round)", "open_j_per_gen", 1.0, ".3e"),
    Column("UAVs closed @100 (J)", "closed_uav_cum_j_paper", 1.0, ".3e"),
    Column("BS closed @100 (J)", "closed_bs_cum_j_paper", 1.0, ".3e"),
    Column("open @100 (J)", "open_cum_j_paper", 1.0, ".3e"),
    Column("UAVs closed @95% (J)", "closed_uav_cum_j_95", 1.0, ".3e"),
    Column("BS closed @95% (J)", "closed_bs_cum_j_95", 1.0, ".3e"),
)


class SyncEnergy(Study[SyncEnergyConfig, SyncEnergyResult]):
    """The sync-energy study (module docstring)."""

    def compute(
        self, config: SyncEnergyConfig, runs: TrainedRuns, context: StudyContext
    ) -> SyncEnergyResult:
        return sync_energy_study(
            mission_formations(config.formation, MISSIONS[config.mission]), config
        )

    def write(self, result: SyncEnergyResult, out_dir: Path) -> list[Path]:
        config = result.config
        paths = plot_sync_energy(
            result.energy,
            result.convergence,
            out_dir / "sync_energy.png",
            num_uavs=result.num_uavs,
            paper_generations=config.energy_generations,
            converged_generation=result.generations_to[config.perturbations[0]][0.95],
            budget_j=ENERGY_BUDGET_J,
            title=f"Synchronisation energy, {result.method} formation, N = {result.num_uavs}: "
            f"first-order radio (50 nJ/bit, 100 pJ/bit/m$^2$), feedback {config.feedback_bits} "
            "bit, "
            f"pilot {config.pilot_bits} bit, beacon {config.beacon_bits} bit (paper Fig. 11)",
        )
        return [*paths, save_table_csv(result.summary, out_dir / "sync_energy_summary.csv")]

    def table(self, result: SyncEnergyResult) -> str:
        config = result.config
        lines = [
            f"One-bit feedback, N = {result.num_uavs}, {config.runs} runs, step "
            f"{config.step_rad:g} rad: first generation where the mean power reaches"
        ]
        for law, reached in result.generations_to.items():
            lines.append(
                f"  {law:10s} "
                + ", ".join(
                    f"{level:.0%} of coherent: {reached[level] if reached[level] >= 0 else 'not'}"
                    for level in CONVERGENCE_LEVELS
                )
                + f" (of {config.generations} generations)"
            )
        lines.append(f"Energy per generation and cumulative ({result.method} formation):")
        lines.append(format_table(result.summary, _SUMMARY_COLUMNS))
        for entry in result.summary:
            energies = {
                "UAVs (closed loop)": float(entry["closed_uav_cum_j_paper"]),
                "BS feedback (closed loop)": float(entry["closed_bs_cum_j_paper"]),
                "open loop": float(entry["open_cum_j_paper"]),
            }
            lines.append(
                f"leg {entry['leg']}, {config.energy_generations} generations: "
                + ", ".join(
                    f"{who} {joules:.3g} J ({'<' if joules < ENERGY_BUDGET_J else '>='} "
                    f"{ENERGY_BUDGET_J:g} J)"
                    for who, joules in energies.items()
                )
            )
        return "\n".join(lines)


SYNC_ENERGY = SyncEnergy(
    name="sync-energy",
    description="paper Fig. 11: energy and convergence of closed/open-loop synchronisation "
    "(formation=laa|raa|RUN_DIR)",
    presets=SYNC_ENERGY_PRESETS,
)
"""Paper Fig. 11."""
