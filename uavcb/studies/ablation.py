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
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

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
from uavcb.plotting import (
    PALETTE,
    Rows,
    column,
    methods_of,
    save_figure,
)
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
            box_half_m=views.box_half_m,
            bs_xy_m=(bs[0], bs[1]),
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


# ----------------------------------------------------------------------------- figures


def plot_formations_top_view(
    rows: Rows,
    png_path: str | Path,
    *,
    box_half_m: float,
    bs_xy_m: tuple[float, float] | None = None,
    titles: Mapping[str, str] | None = None,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Top view of formations, one panel per method (paper Fig. 8).

    The formation's UAVs are coloured by altitude and sized by excitation weight; the start
    positions are hollow grey circles joined to the formation slots; an arrow points toward
    the BS.

    Args:
        rows: columns ``method``, ``uav``, ``stage`` (``start`` or ``formation``), ``x_m``,
            ``y_m``, ``z_m``, ``weight``.
        png_path: where to save the PNG; the CSV goes beside it.
        box_half_m: half side L / 2 of the flight box [m] (the box is outlined).
        bs_xy_m: horizontal BS position [m] (its direction is drawn).
        titles: method -> panel title (e.g. with the leg's rate and energy).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    methods = methods_of(rows)
    figure = Figure(figsize=(3.7 * max(len(methods), 1) + 0.9, 4.1), layout="constrained")
    FigureCanvasAgg(figure)
    grid = figure.subplots(1, max(len(methods), 1), sharey=True, squeeze=False)[0]
    formation = [row for row in rows if row["stage"] == "formation"]
    heights = column(formation, "z_m") or [0.0, 1.0]
    z_low, z_high = min(heights), max(heights)
    if z_high - z_low < 1e-6:
        z_low, z_high = z_low - 1.0, z_high + 1.0
    mappable = None
    for axes, method in zip(grid, methods, strict=False):
        mine = {row["uav"]: row for row in formation if row["method"] == method}
        starts = {
            row["uav"]: row for row in rows if row["method"] == method and row["stage"] == "start"
        }
        for uav, start in starts.items():
            if uav in mine:
                axes.plot(
                    [float(start["x_m"]), float(mine[uav]["x_m"])],
                    [float(start["y_m"]), float(mine[uav]["y_m"])],
                    color="0.75",
                    linewidth=0.6,
                    zorder=1,
                )
        start_rows = list(starts.values())
        axes.scatter(
            column(start_rows, "x_m"),
            column(start_rows, "y_m"),
            s=18,
            facecolors="none",
            edgecolors="0.55",
            linewidths=0.8,
            label="start",
            zorder=2,
        )
        slots = list(mine.values())
        mappable = axes.scatter(
            column(slots, "x_m"),
            column(slots, "y_m"),
            c=column(slots, "z_m"),
            s=[12 + 40 * w for w in column(slots, "weight")],
            cmap="viridis",
            vmin=z_low,
            vmax=z_high,
            edgecolors="black",
            linewidths=0.5,
            label="formation",
            zorder=3,
        )
        half = box_half_m
        axes.plot(
            [-half, half, half, -half, -half],
            [-half, -half, half, half, -half],
            color="0.3",
            linewidth=0.8,
            linestyle="--",
        )
        if bs_xy_m is not None:
            # A compass in the top-left corner (equal aspect: directions are true).
            norm = math.hypot(*bs_xy_m) or 1.0
            ux, uy = bs_xy_m[0] / norm, bs_xy_m[1] / norm
            centre = (0.13, 0.87)
            axes.annotate(
                "",
                xy=(centre[0] + 0.08 * ux, centre[1] + 0.08 * uy),
                xytext=(centre[0] - 0.08 * ux, centre[1] - 0.08 * uy),
                xycoords="axes fraction",
                arrowprops={"arrowstyle": "-|>", "color": PALETTE[4], "linewidth": 1.6},
                zorder=5,
            )
            axes.text(
                centre[0],
                centre[1] - 0.13,
                "to BS",
                transform=axes.transAxes,
                color=PALETTE[4],
                fontsize=8,
                ha="center",
                va="top",
            )
        axes.set_xlim(-1.08 * half, 1.08 * half)
        axes.set_ylim(-1.08 * half, 1.08 * half)
        axes.set_aspect("equal")
        axes.grid(True, alpha=0.3)
        axes.set_xlabel("x (m)")
        axes.set_title((titles or {}).get(method, method), fontsize=9)
    grid[0].set_ylabel("y (m)")
    if mappable is not None:
        figure.colorbar(mappable, ax=list(grid), label="altitude z (m)", shrink=0.85)
        grid[0].legend(loc="lower left", fontsize=7.5, markerscale=0.8)
    if title:
        figure.suptitle(title, fontsize=10)
    return save_figure(figure, rows, png_path)
