"""Paper Fig. 7 (``fig:ablation_analysis``) and Fig. 8 (``fig:first_trick``): ablation of the
three techniques of HATRPO-UCB.

Grid: HATRPO-UCB, and HATRPO-UCB without one technique each — the plain (Cartesian)
observation instead of the enhanced one (``env.observation=plain``); the environment-provided
(``env.global_state=ep``) or the concatenated-observation (``=fp``) global state instead of the
agent-specific one; a Gaussian instead of a Beta policy (``learner.policy=gaussian``).

* Fig. 7a: reward versus epoch of every variant (the paper: each removal lowers the reward).
* Fig. 7b: critic loss (``losses/value_loss``, on normalised targets, so comparable) for the
  three global states (the paper: agent-specific lowest, FP least stable).
* Fig. 7c: flight energy per UAV with and without the Beta policy (the paper: ~700 J with Beta,
  clearly higher without).
* Fig. 8: top view of the BS-1 formation of the two-BS mission with and without the
  observation enhancement (first seed's run; the paper: enhanced UAVs gather and lean toward
  the BS, plain ones scatter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from uavcb.env.missions import PAPER_MISSION
from uavcb.evaluate import mission_trace
from uavcb.experiments.grid import Grid, GridConfig, Variant
from uavcb.experiments.learning import (
    LEARNING_PRESETS,
    CurveFigure,
    LearningResult,
    learning_result,
    learning_table,
    write_curves,
)
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.plotting.formations import plot_formations_top_view
from uavcb.runs import load_policy
from uavcb.tables import Row

__all__ = [
    "ABLATION",
    "FIGURES",
    "FORMATION_VARIANTS",
    "VARIANTS",
    "FormationViews",
    "formation_views",
    "write_formation_views",
]

VARIANTS: tuple[Variant, ...] = (
    Variant(
        key="plain-obs",
        label="w/o observation enhancement",
        algo="hatrpo-ucb",
        overrides=("env.observation=plain",),
    ),
    Variant(
        key="ep-state",
        label="w/o agent-specific state (EP)",
        algo="hatrpo-ucb",
        overrides=("env.global_state=ep",),
    ),
    Variant(
        key="fp-state",
        label="w/o agent-specific state (FP)",
        algo="hatrpo-ucb",
        overrides=("env.global_state=fp",),
    ),
    Variant(
        key="gaussian",
        label="w/o Beta policy (Gaussian)",
        algo="hatrpo-ucb",
        overrides=("learner.policy=gaussian",),
    ),
    Variant(key="full", label="HATRPO-UCB", algo="hatrpo-ucb"),
)
"""HATRPO-UCB without each technique, and with all (last, drawn on top)."""

FIGURES: tuple[CurveFigure, ...] = (
    CurveFigure(
        stem="fig7a_ablation_reward",
        metric="eval/reward",
        ylabel="Reward per agent (evaluation tasks)",
        title="Effectiveness of the techniques (paper Fig. 7a)",
    ),
    CurveFigure(
        stem="fig7b_critic_loss_global_state",
        metric="losses/value_loss",
        ylabel="Critic loss (normalised targets)",
        title="Critic learning under different global states (paper Fig. 7b)",
        variants=("ep-state", "fp-state", "full"),
        smooth=0.02,
        log_y=True,
    ),
    CurveFigure(
        stem="fig7c_energy_beta",
        metric="eval/energy_j",
        ylabel="Flight energy per UAV (J)",
        title="Energy with and without the Beta policy (paper Fig. 7c)",
        variants=("gaussian", "full"),
        per_uav=True,
    ),
)
"""Fig. 7a-c."""

FORMATION_VARIANTS: tuple[str, ...] = ("plain-obs", "full")
"""Fig. 8: (a) without, (b) with the observation enhancement."""


@dataclass(frozen=True)
class FormationViews:
    """Fig. 8's data: the start and BS-1 formation of each variant's first seed."""

    rows: list[Row]
    """``method, uav, stage, x_m, y_m, z_m, weight`` per UAV and stage."""
    titles: dict[str, str]
    """Method label -> panel title (rate and energy of the leg)."""
    box_half_m: float
    """Half the side of the flight area [m]."""


def formation_views(runs: TrainedRuns) -> FormationViews:
    """Fig. 8: fly the mission with the first run of each of :data:`FORMATION_VARIANTS`."""
    labels, finished = runs.grid.labels, runs.finished
    rows: list[Row] = []
    titles: dict[str, str] = {}
    for key in FORMATION_VARIANTS:
        if not finished.get(key):
            continue
        trace = mission_trace(load_policy(finished[key][0]), PAPER_MISSION)
        leg = trace.legs[0]
        label = labels[key]
        titles[label] = (
            f"{label}\nrate {leg['rate_bps'] / 1e6:.4g} Mbit/s, energy {leg['energy_j']:.0f} J"
        )
        for stage, name in ((0, "start"), (1, "formation")):
            rows.extend(
                {
                    "method": label,
                    "uav": uav,
                    "stage": name,
                    "x_m": float(trace.positions_m[stage, uav, 0]),
                    "y_m": float(trace.positions_m[stage, uav, 1]),
                    "z_m": float(trace.positions_m[stage, uav, 2]),
                    "weight": float(trace.weights[stage, uav]),
                }
                for uav in range(trace.positions_m.shape[1])
            )
    return FormationViews(rows, titles, runs.scenario.area_length_m / 2)


def write_formation_views(views: FormationViews, out_dir: Path) -> list[Path]:
    """Fig. 8 (nothing when no variant has a finished run)."""
    if not views.rows:
        return []
    bs = PAPER_MISSION.bs_positions_m[0]
    return list(
        plot_formations_top_view(
            views.rows,
            out_dir / "fig8_formation_observation.png",
            bs_azimuth_rad=dict.fromkeys(views.titles, math.atan2(bs[1], bs[0])),
            box_half_m=views.box_half_m,
            titles=views.titles,
            title="BS-1 formation with and without observation enhancement (paper Fig. 8)",
        )
    )


@dataclass(frozen=True)
class AblationResult:
    """Fig. 7's learning curves and Fig. 8's formations."""

    learning: LearningResult
    """The grid's runs, final values and baseline levels."""
    views: FormationViews
    """Fig. 8."""


class Ablation(Study[GridConfig, AblationResult]):
    """Paper Fig. 7-8 (module docstring)."""

    def grid(self, config: GridConfig) -> Grid:
        return Grid.of(VARIANTS, config)

    def compute(
        self, config: GridConfig, runs: TrainedRuns, context: StudyContext
    ) -> AblationResult:
        return AblationResult(learning_result(FIGURES, runs), formation_views(runs))

    def write(self, result: AblationResult, out_dir: Path) -> list[Path]:
        return [
            *write_curves(FIGURES, result.learning, out_dir),
            *write_formation_views(result.views, out_dir),
        ]

    def table(self, result: AblationResult) -> str:
        return learning_table(FIGURES, result.learning)


ABLATION = Ablation(
    name="ablation",
    description="paper Fig. 7-8: HATRPO-UCB without each technique",
    presets=LEARNING_PRESETS,
)
"""Paper Fig. 7 and 8."""
