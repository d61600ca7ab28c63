"""Rate of the two-BS mission under imperfect synchronisation (paper Sec. 5.6, Fig. 10).

Each UAV's carrier carries a residual phase error ``eps_i``, i.i.d. von Mises (Tikhonov) with
concentration ``gamma`` (paper Eq. 24-25). For a formation steered to its BS the gain becomes ::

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
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import brentq

from uavcb.env.missions import MISSIONS, PAPER_MISSION
from uavcb.evaluate import MissionFormation, link_geometry, mission_formations
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.physics import array_gain, directivity, steering_phases, transmission_rate
from uavcb.physics.sync import expected_gain, mean_resultant_length, sample_von_mises
from uavcb.plotting import (
    ROUND_TICKS,
    Rows,
    colors_for,
    column,
    gridded,
    log_ticks,
    methods_of,
    new_figure,
    save_figure,
    save_table_csv,
)
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_choice

__all__ = [
    "PhaseErrorConfig",
    "PHASE_ERROR_PRESETS",
    "PhaseErrorResult",
    "phase_error_study",
    "concentration_for_fraction",
]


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
    run: str = ""
    """A trained run directory whose policy is studied beside LAA and RAA (empty: none)."""
    mission: str = PAPER_MISSION.name
    """The mission whose legs are studied."""

    def __post_init__(self) -> None:
        check_choice(self, "mission", MISSIONS)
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
class PhaseErrorResult:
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
    num_uavs: int
    """Swarm size N of the formations."""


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
) -> PhaseErrorResult:
    """Monte-Carlo and closed-form rates of every formation under phase errors.

    Args:
        formations: the formations to study (e.g. every leg of LAA, RAA and a trained policy,
            :func:`uavcb.evaluate.mission_formations`); all with the same N.
        config: grid and budget (default :class:`PhaseErrorConfig`).

    Returns:
        :class:`PhaseErrorResult`, rows ordered by method, leg, gamma.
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
    return PhaseErrorResult(
        rows=rows, summary=summary, draws=config.draws, num_uavs=int(formations[0].weights.numel())
    )


# ----------------------------------------------------------------------------- figures


def plot_phase_error(
    rows: Rows, png_path: str | Path, *, draws: int, title: str | None = None
) -> tuple[Path, Path]:
    """Rate under von Mises phase errors versus their concentration gamma (paper Fig. 10).

    One panel per mission leg; per method the Monte-Carlo mean rate (markers, 95 % confidence
    interval as error bars), the 2.5-97.5 % spread of the draws (band), the rate at the
    closed-form expected gain (dashed) and the perfectly synchronised rate (dotted).

    Args:
        rows: columns ``method``, ``leg``, ``bs_distance_m``, ``gamma``, ``rate_bps_perfect``,
            ``rate_bps_mc_mean``, ``rate_bps_mc_ci_low``, ``rate_bps_mc_ci_high``,
            ``rate_bps_mc_p2_5``, ``rate_bps_mc_p97_5``, ``rate_bps_at_expected_gain``.
        png_path: where to save the PNG; the CSV goes beside it.
        draws: Monte-Carlo draws per gamma (legend).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    legs = list(dict.fromkeys(int(row["leg"]) for row in rows))
    methods = methods_of(rows)
    colors = colors_for(methods)
    markers = dict(zip(methods, ("o", "s", "^", "D", "v", "P", "X", "*"), strict=False))
    figure = new_figure(5.6 * len(legs) + 0.4, 4.6)
    panels = figure.subplots(1, len(legs), squeeze=False)[0]
    for axes, leg in zip(panels, legs, strict=True):
        gridded(axes)
        own = [row for row in rows if int(row["leg"]) == leg]
        for index, method in enumerate(methods):
            mine = [row for row in own if row["method"] == method]
            color = colors[method]
            gamma = column(mine, "gamma")
            mean = [v / 1e6 for v in column(mine, "rate_bps_mc_mean")]
            low = [v / 1e6 for v in column(mine, "rate_bps_mc_ci_low")]
            high = [v / 1e6 for v in column(mine, "rate_bps_mc_ci_high")]
            if index == 0:  # the spread is alike for every method: one band keeps it legible
                axes.fill_between(
                    gamma,
                    [v / 1e6 for v in column(mine, "rate_bps_mc_p2_5")],
                    [v / 1e6 for v in column(mine, "rate_bps_mc_p97_5")],
                    color=color,
                    alpha=0.13,
                    linewidth=0,
                    label=f"{method}: 2.5-97.5 % of the {draws} draws",
                )
            axes.errorbar(
                gamma,
                mean,
                yerr=[
                    [m - lo for m, lo in zip(mean, low, strict=True)],
                    [hi - m for m, hi in zip(mean, high, strict=True)],
                ],
                color=color,
                marker=markers[method],
                markersize=4.5,
                linewidth=1.5,
                capsize=2.5,
                label=f"{method}: Monte-Carlo mean rate (95 % CI)",
            )
            axes.plot(
                gamma,
                [v / 1e6 for v in column(mine, "rate_bps_at_expected_gain")],
                color=color,
                linestyle="--",
                linewidth=1.1,
            )
            perfect = float(mine[0]["rate_bps_perfect"]) / 1e6
            axes.axhline(perfect, color=color, linestyle=":", linewidth=1.1)
        distance_km = float(own[0]["bs_distance_m"]) / 1e3
        axes.set_xscale("log")
        low_gamma, high_gamma = min(column(own, "gamma")), max(column(own, "gamma"))
        axes.set_xlim(low_gamma, high_gamma)
        log_ticks(axes.xaxis, [t for t in ROUND_TICKS if low_gamma <= t <= high_gamma])
        axes.set_ylim(bottom=0.0)
        axes.set_xlabel(r"Phase-error concentration $\gamma$ ($\approx 1/\sigma^2$, rad$^{-2}$)")
        axes.set_ylabel("Transmission rate (Mbit/s)")
        axes.set_title(f"Leg {leg}: BS {leg} at {distance_km:.2f} km", fontsize=10)
    legend = panels[-1]
    legend.plot(
        [], [], color="0.3", linestyle="--", linewidth=1.1, label="rate at closed-form E[G]"
    )
    legend.plot([], [], color="0.3", linestyle=":", linewidth=1.1, label="perfect synchronisation")
    legend.legend(loc="lower right", fontsize=7.5)
    if title:
        figure.suptitle(title, fontsize=10.5)
    return save_figure(figure, rows, png_path)


# ----------------------------------------------------------------------------- the study


def formations_with_run(run: str, mission_name: str) -> list[MissionFormation]:
    """The legs of LAA and RAA, and of the run (if given) in its own scenario (the formations
    fly in the run's scenario too, so that every method sees the same physics)."""
    mission = MISSIONS[mission_name]
    learned = mission_formations(run, mission) if run else []
    scenario = learned[0].scenario if learned else None
    return [
        *mission_formations("laa", mission, scenario),
        *mission_formations("raa", mission, scenario),
        *learned,
    ]


_SUMMARY_COLUMNS = (
    Column("method", "method"),
    Column("leg", "leg"),
    Column("perfect (bit/s)", "rate_bps_perfect", 1.0, ".4e"),
    Column("gamma min", "gamma_min", 1.0, ".3g"),
    Column("rate there (bit/s)", "rate_bps_at_gamma_min", 1.0, ".4e"),
    Column("of perfect", "fraction_at_gamma_min", 1.0, ".3f"),
    Column("gamma max", "gamma_max", 1.0, ".3g"),
    Column("of perfect", "fraction_at_gamma_max", 1.0, ".4f"),
    Column("gamma_90", "gamma_90", 1.0, ".3g"),
    Column("gamma_99", "gamma_99", 1.0, ".3g"),
)


class PhaseError(Study[PhaseErrorConfig, PhaseErrorResult]):
    """The phase-error study (module docstring)."""

    def compute(
        self, config: PhaseErrorConfig, runs: TrainedRuns, context: StudyContext
    ) -> PhaseErrorResult:
        return phase_error_study(formations_with_run(config.run, config.mission), config)

    def write(self, result: PhaseErrorResult, out_dir: Path) -> list[Path]:
        num_uavs = result.num_uavs
        paths = plot_phase_error(
            result.rows,
            out_dir / "phase_error.png",
            draws=result.draws,
            title=f"Two-BS mission under von Mises phase errors: N = {num_uavs} UAVs, "
            f"{result.draws} draws per $\\gamma$ (paper Fig. 10)",
        )
        return [*paths, save_table_csv(result.summary, out_dir / "phase_error_summary.csv")]

    def table(self, result: PhaseErrorResult) -> str:
        return (
            f"Mission rate under phase errors (N = {result.num_uavs}, {result.draws} draws per "
            "gamma; "
            "gamma_90/99: closed-form rate at 90 % / 99 % of perfect):\n"
            + format_table(result.summary, _SUMMARY_COLUMNS)
        )


PHASE_ERROR = PhaseError(
    name="phase-error",
    description="paper Fig. 10: mission rate of LAA, RAA (and run=RUN_DIR) under von Mises "
    "phase errors vs gamma",
    presets=PHASE_ERROR_PRESETS,
)
"""Paper Fig. 10."""
