"""Generalisation beyond the training tasks: BS distances outside 1-10 km and unseen azimuths.

The paper trains and evaluates on BSs 1-10 km from the area centre, in every direction
(Sec. 5.1). This study asks what a trained policy does for a BS outside that range, and in a
direction it never saw:

* Training: HATRPO-UCB and MAPPO through the sweep (:mod:`uavcb.experiments.sweep`, budget
  of a sweep preset) on BS distances U[1, 10] km (the paper's) with the BS azimuth uniform in
  the training range only (default [-pi, pi/2]); the sector (pi/2, pi) is held out. The runs
  live in ``<runs_dir>/generalisation-<budget>/``: resumable, on any sweep backend.
* Evaluation: explicit tasks (:meth:`uavcb.env.UVAAEnv.reset` with ``task=``), deterministic
  actions, all tasks of a method in one env batch: ``num_distances`` log-spaced distances over
  0.5-20 km x two azimuth groups (``seen``: the training range; ``held-out``: the sector) x
  ``tasks_per_distance`` tasks. Task k has the same start formation and start weights (seeded,
  drawn once) and the same place in its sector, azimuth = low + (k + 1/2) / K (high - low)
  (evenly spread, strictly inside), at every distance and in both groups: a paired design.
  LAA and RAA (:func:`uavcb.runs.load_policy`) fly the same tasks.
* Statistics: per method, group and distance the mean over seeds and tasks of the rate [bit/s],
  the swarm's flight energy [J], the reward per agent, the gain and the d_min violations (UAV
  pairs), with a 95 % percentile-bootstrap interval resampling seeds and tasks
  (:func:`uavcb.experiments.stats.interval_estimate` of the ``[seeds, tasks]`` scores); and
  ``rate_vs_laa``, the rate over LAA's rate on the same task: the rate falls with distance (paper
  Eq. 2-3), the ratio does not, so it is the comparable quantity across distances;
  ``energy_vs_laa`` likewise pairs each task's energy with LAA's from the same start (the start
  formation dominates the spread of the energy). The summary averages each task over the distances
  below, inside and above the training range.

Out-of-range BSs in the env and the observation (checked by tests/test_generalisation.py):

* The env accepts any finite BS of an explicit task (it validates start positions and
  weights only); the rate, the elevation, the LoS probability and the reward are defined at
  every distance. Nothing in :mod:`uavcb.env.core` or :mod:`uavcb.env.features` normalises by
  the training distance range except the *plain* observation's BS coordinates
  (BS / max training distance, declared unbounded: 2.0 at 20 km, no clip; not used here).
* The enhanced observation (every method here) holds no BS distance. The distance enters
  through ``theta_i / pi``, the polar angle of the BS seen from UAV i, pi/2 + atan(z_i / r_i)
  with r_i the horizontal UAV-BS distance: finite, inside its declared bounds [0, 1] at
  every distance and never clipped. Training (1-10 km, z 100-120 m) spans theta_i / pi in
  about [0.503, 0.541]; 20 km gives about 0.502 (the input moves by < 0.002 past 10 km),
  0.5 km up to about 0.587 (by about as much as the training span's whole width). The
  reference point (the BS clamped to the flight box) is a corner or edge point of the box for
  any BS outside its footprint, the same at 0.5 and 20 km except within asin(L / 2d) of an
  axis. The clamps of :mod:`uavcb.env.features` (d_i, d_io, d_ji over D_box at 1; box
  coordinates) bound in-box quantities and only absorb float rounding.
* Held-out azimuths give ``phi_i / pi`` in about (0.5, 1), values training never produced;
  note the wrap at +-pi: a held-out BS just below azimuth pi stands next to a training BS
  just above -pi, but phi_i / pi is about +1 for one and -1 for the other.

Outputs (``out``): ``<metric>_vs_distance.png`` with its CSV (rate, relative rate, energy,
reward, gain, violations; seen and held-out panels, training distances shaded),
``generalisation.csv`` (every row), ``generalisation_summary.csv`` (below / in / above the
training range x seen / held-out) and ``sources.csv`` (which run fed which method).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from uavcb.env.core import Task
from uavcb.evaluate import deploy
from uavcb.experiments.grid import Grid, GridConfig, Variant, algorithm_variants
from uavcb.experiments.stats import interval_estimate
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.plotting import (
    FORMATION_GREYS,
    ROUND_TICKS,
    Rows,
    band_line,
    colors_for,
    column,
    finish_figure,
    gridded,
    log_ticks,
    methods_of,
    new_figure,
    palette_for,
    save_table_csv,
)
from uavcb.registry import COMPARED_LEARNERS, label_of
from uavcb.runs import FIXED_POLICIES, DeterministicPolicy, load_policy
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, is_number

__all__ = [
    "FIGURES",
    "GENERALISATION_PRESETS",
    "LEARNER_KEYS",
    "DistanceFigure",
    "EvaluationTasks",
    "GeneralisationConfig",
    "Generalisation",
    "GeneralisationResult",
    "distance_rows",
    "evaluate_methods",
    "evaluation_tasks",
    "headline_rows",
    "learner_variants",
    "summary_rows",
]

logger = logging.getLogger(__name__)

Interval = tuple[float, float]
Array = NDArray[np.float64]
Outcomes = dict[str, dict[str, Array]]
"""method label -> metric -> ``[S, G, D, K]`` values (seeds, azimuth groups, distances, tasks)."""

LEARNER_KEYS: tuple[str, ...] = ("mappo", "hatrpo-ucb")
"""The trained methods (names of :data:`uavcb.registry.ALGORITHMS`)."""

RATIO_BASELINE = "LAA"
"""The method whose rate on the same task normalises ``rate_vs_laa``."""

_F64 = torch.float64
_TWO_PI = 2 * math.pi


def _check_interval(
    config: object, name: str, rule: str, valid: Callable[[float, float], bool]
) -> None:
    """``config.name`` is ``(low, high)``, finite, ``low < high`` and ``valid(low, high)``."""
    value = getattr(config, name)
    if not (
        isinstance(value, tuple | list)
        and len(value) == 2
        and all(is_number(v) for v in value)
        and value[0] < value[1]
        and valid(*value)
    ):
        raise ValueError(f"{name} must be (low, high) with low < high and {rule}, got {value!r}")


def _arc_overlap_rad(a: Interval, b: Interval) -> float:
    """Length of the intersection of two azimuth intervals on the circle [rad]."""
    return sum(
        max(0.0, min(a[1], b[1] + shift) - max(a[0], b[0] + shift))
        for shift in (_TWO_PI * turns for turns in range(-2, 3))
    )


@dataclass(frozen=True, kw_only=True)
class GeneralisationConfig(GridConfig):
    """Training split, training budget and evaluation grid of the generalisation study."""

    seeds: int = 2
    """Training seeds 0 .. seeds - 1 of each learner."""
    train_distance_range_m: Interval = (1000.0, 10000.0)
    """BS distance range of training [m] (the paper's 1-10 km)."""
    train_azimuth_range_rad: Interval = (-math.pi, math.pi / 2)
    """BS azimuth range of training [rad], within [-2 pi, 2 pi]."""
    heldout_azimuth_range_rad: Interval = (math.pi / 2, math.pi)
    """Sector of BS azimuths never trained on [rad]; must not overlap training's (mod 2 pi)."""
    eval_distance_range_m: Interval = (500.0, 20000.0)
    """Evaluation distances span this range [m], log-spaced, both ends included."""
    num_distances: int = 12
    """Number of evaluation distances (>= 2)."""
    tasks_per_distance: int = 32
    """Evaluation tasks per distance in each azimuth group."""
    eval_seed: int = 2025
    """Seed of the evaluation tasks' start formations and start weights."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "tasks_per_distance")
        check_int(self, "num_distances", minimum=2)
        check_int(self, "eval_seed", minimum=0)
        for name in ("train_distance_range_m", "eval_distance_range_m"):
            _check_interval(self, name, "low > 0", lambda low, _: low > 0)
        for name in ("train_azimuth_range_rad", "heldout_azimuth_range_rad"):
            _check_interval(
                self,
                name,
                "both within [-2 pi, 2 pi]",
                lambda low, high: -_TWO_PI <= low and high <= _TWO_PI,
            )
        overlap = _arc_overlap_rad(self.train_azimuth_range_rad, self.heldout_azimuth_range_rad)
        if overlap > 1e-9:
            raise ValueError(
                f"heldout_azimuth_range_rad must not overlap train_azimuth_range_rad "
                f"{self.train_azimuth_range_rad!r} modulo 2 pi, got "
                f"{self.heldout_azimuth_range_rad!r} (overlap {overlap:.3g} rad)"
            )

    @property
    def sweep_name(self) -> str:
        """The runs folder of the grid: ``generalisation-<budget>`` (its runs train on a
        training split of the azimuths)."""
        return f"generalisation-{self.budget}"

    @property
    def distances_m(self) -> tuple[float, ...]:
        """``[D]`` evaluation distances [m], log-spaced."""
        return tuple(
            float(d) for d in np.geomspace(*self.eval_distance_range_m, self.num_distances)
        )

    @property
    def azimuth_groups(self) -> tuple[tuple[str, Interval], ...]:
        """``[G]`` (name, azimuth range [rad]): ``seen`` (training's), ``held-out``."""
        return (
            ("seen", self.train_azimuth_range_rad),
            ("held-out", self.heldout_azimuth_range_rad),
        )

    @property
    def description(self) -> str:
        """One line for the CLI help."""
        return (
            f"{self.budget} training budget x {self.seeds} seeds; {self.num_distances} "
            f"distances x 2 azimuth groups x {self.tasks_per_distance} tasks"
        )

    def distance_band(self, distance_m: float) -> str:
        """``below``, ``in range`` or ``above`` the training distances."""
        low, high = self.train_distance_range_m
        if distance_m < low * (1 - 1e-9):
            return "below"
        return "above" if distance_m > high * (1 + 1e-9) else "in range"


GENERALISATION_PRESETS: dict[str, GeneralisationConfig] = {
    "tiny": GeneralisationConfig(budget="tiny", seeds=2, num_distances=4, tasks_per_distance=4),
    "quick": GeneralisationConfig(),
    "paper": GeneralisationConfig(
        budget="paper", seeds=3, num_distances=16, tasks_per_distance=128
    ),
}
"""Presets: ``tiny`` (tests: N = 3, 3 epochs), ``quick`` (N = 16, the sweep's quick budget,
2 seeds, 12 distances x 2 x 32 tasks), ``paper`` (the paper's budget, 3 seeds, 16 x 2 x 128)."""


# ----------------------------------------------------------------------------- training
def _range_override(key: str, interval: Interval) -> str:
    return f"{key}=[{float(interval[0])!r},{float(interval[1])!r}]"


def learner_variants(config: GeneralisationConfig) -> tuple[Variant, ...]:
    """HATRPO-UCB and MAPPO on the training distances and azimuths."""
    overrides = (
        _range_override("scenario.bs_distance_range_m", config.train_distance_range_m),
        _range_override("scenario.bs_azimuth_range_rad", config.train_azimuth_range_rad),
    )
    return tuple(
        replace(variant, overrides=(*variant.overrides, *overrides))
        for variant in algorithm_variants(LEARNER_KEYS)
    )


# ----------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class EvaluationTasks:
    """Every evaluation task, flattened in (group, distance, task) order into one batch."""

    task: Task
    """``B = G D K`` tasks: start ``[B, N, 3]`` [m], weights ``[B, N]``, BS ``[B, 3]`` [m]."""
    distance_m: Tensor
    """``[G, D, K]`` horizontal BS distance from the area centre [m] (float64)."""
    azimuth_rad: Tensor
    """``[G, D, K]`` BS azimuth around the area centre [rad] (float64)."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(G, D, K)``."""
        g, d, k = self.distance_m.shape
        return g, d, k

    @property
    def size(self) -> int:
        """Batch size B."""
        return self.distance_m.numel()


def evaluation_tasks(config: GeneralisationConfig, scenario: Scenario) -> EvaluationTasks:
    """The evaluation tasks of ``config`` in ``scenario`` (float64, CPU).

    Start positions (uniform in the box, d_min apart) and start weights are drawn once per task
    index k with ``config.eval_seed`` and shared by every distance and group; the BS of task k
    in group g at distance d_j stands at ``d_j (cos a_gk, sin a_gk, 0)`` with
    ``a_gk = low_g + (k + 1/2) / K (high_g - low_g)``.
    """
    k = config.tasks_per_distance
    start = study_task_set(scenario, k, config.eval_seed)
    fraction = (torch.arange(k, dtype=_F64) + 0.5) / k  # [K]
    azimuth = torch.stack(
        [low + (high - low) * fraction for _, (low, high) in config.azimuth_groups]
    )  # [G, K]
    distance = torch.tensor(config.distances_m, dtype=_F64)  # [D]
    shape = (azimuth.shape[0], distance.shape[0], k)
    distance_grid = distance.view(1, -1, 1).expand(shape)
    azimuth_grid = azimuth.unsqueeze(1).expand(shape)
    bs = torch.stack(
        (
            distance_grid * torch.cos(azimuth_grid),
            distance_grid * torch.sin(azimuth_grid),
            torch.zeros(shape, dtype=_F64),
        ),
        dim=-1,
    )
    n = scenario.num_uavs
    task = Task(
        start.start_positions.expand(*shape, n, 3).reshape(-1, n, 3),
        start.start_weights.expand(*shape, n).reshape(-1, n),
        bs.reshape(-1, 3),
    )
    return EvaluationTasks(task, distance_grid.contiguous(), azimuth_grid.contiguous())


def _outcomes(policy: DeterministicPolicy, tasks: EvaluationTasks) -> dict[str, Array]:
    """One deterministic slot of every task in ``policy``'s deployed env (C5 safety layer on):
    metric -> ``[G, D, K]``; ``violated_pairs`` counts the decisions' pairs (before the layer)."""
    result = deploy(policy, tasks.task).step
    values = {
        "rate_bps": result.info["rate_bps"],
        "energy_j": result.info["total_energy_j"],
        "reward": result.reward.mean(dim=-1),
        "gain": result.info["gain"],
        "violated_pairs": result.info["violated_pairs_decided"],
    }
    return {name: v.double().cpu().numpy().reshape(tasks.shape) for name, v in values.items()}


def evaluate_methods(
    config: GeneralisationConfig, runs: Mapping[str, Sequence[Path]], scenario: Scenario
) -> Outcomes:
    """The fixed baselines (LAA, RAA, stay) and every finished run on the evaluation tasks.

    Args:
        runs: learner variant key -> finished run directories (one per seed; none = left out).
        scenario: the training scenario (swarm, box; its BS ranges play no part).

    Returns:
        method label -> metric -> ``[S, G, D, K]``: ``rate_bps``, ``energy_j``, ``reward``,
        ``gain``, ``violated_pairs``, and ``rate_vs_laa``, ``energy_vs_laa`` (over LAA's on the
        same task) (S = 1 for the formations).
    """
    tasks = evaluation_tasks(config, scenario)
    per_seed = {
        label_of(name): [_outcomes(load_policy(name, scenario=scenario), tasks)]
        for name in FIXED_POLICIES
    }
    for variant in learner_variants(config):
        if runs.get(variant.key):
            per_seed[variant.label] = [_outcomes(load_policy(r), tasks) for r in runs[variant.key]]
    reference = per_seed[RATIO_BASELINE][0]
    outcomes: Outcomes = {}
    for label, seeds in per_seed.items():
        stacked = {metric: np.stack([seed[metric] for seed in seeds]) for metric in seeds[0]}
        stacked["rate_vs_laa"] = stacked["rate_bps"] / reference["rate_bps"]
        stacked["energy_vs_laa"] = stacked["energy_j"] / reference["energy_j"]
        outcomes[label] = stacked
    return outcomes


# ----------------------------------------------------------------------------- statistics
def _degrees(interval: Interval) -> str:
    return " to ".join(f"{math.degrees(a):.0f}" for a in interval) + " deg"


def _panel(group: str, interval: Interval) -> str:
    return f"{group} azimuths, {_degrees(interval)}"


def _series(config: GeneralisationConfig, outcomes: Outcomes) -> Iterator[tuple[Row, Array]]:
    """Per method, metric and azimuth group: the identifying columns and ``[S, D, K]``."""
    for method, metrics in outcomes.items():
        for metric, values in metrics.items():
            for index, (group, interval) in enumerate(config.azimuth_groups):
                columns: Row = {
                    "method": method,
                    "metric": metric,
                    "azimuths": group,
                    "panel": _panel(group, interval),
                }
                yield columns, values[:, index]


def _statistics(values: Array) -> Row:
    interval = interval_estimate(values)
    return {
        "mean": interval.estimate,
        "ci_low": interval.low,
        "ci_high": interval.high,
        "n_seeds": interval.n_runs,
        "n_tasks": interval.n_tasks,
    }


def distance_rows(config: GeneralisationConfig, outcomes: Outcomes) -> list[Row]:
    """Per method, metric, azimuth group and distance: mean and 95 % CI over seeds and tasks.

    Returns:
        Rows ``method, metric, azimuths, panel, distance_m, distance_band, mean, ci_low,
        ci_high, n_seeds, n_tasks``.
    """
    return [
        {
            **columns,
            "distance_m": distance,
            "distance_band": config.distance_band(distance),
            **_statistics(values[:, j]),
        }
        for columns, values in _series(config, outcomes)
        for j, distance in enumerate(config.distances_m)
    ]


def summary_rows(config: GeneralisationConfig, outcomes: Outcomes) -> list[Row]:
    """Per method, metric, azimuth group and distance band (below / in / above the training
    range): each task's mean over the band's distances, then mean and 95 % CI over seeds and
    tasks.

    Returns:
        Rows ``method, metric, azimuths, distance_band, distance_low_m, distance_high_m,
        n_distances, mean, ci_low, ci_high, n_seeds, n_tasks``.
    """
    bands: dict[str, list[int]] = {}
    for j, distance in enumerate(config.distances_m):
        bands.setdefault(config.distance_band(distance), []).append(j)
    rows: list[Row] = []
    for columns, values in _series(config, outcomes):
        for band in ("below", "in range", "above"):
            chosen = bands.get(band, [])
            if not chosen:
                continue
            rows.append(
                {
                    **{key: value for key, value in columns.items() if key != "panel"},
                    "distance_band": band,
                    "distance_low_m": config.distances_m[chosen[0]],
                    "distance_high_m": config.distances_m[chosen[-1]],
                    "n_distances": len(chosen),
                    **_statistics(values[:, chosen].mean(axis=1)),
                }
            )
    return rows


def headline_rows(summary: Sequence[Row]) -> list[Row]:
    """Per method, azimuth group and band: every metric's mean, ``rate_vs_laa`` with its CI."""
    table: dict[tuple[object, object, object], Row] = {}
    for row in summary:
        line = table.setdefault(
            (row["method"], row["azimuths"], row["distance_band"]),
            {
                "method": row["method"],
                "azimuths": row["azimuths"],
                "distance_band": row["distance_band"],
                "distance_low_m": row["distance_low_m"],
                "distance_high_m": row["distance_high_m"],
            },
        )
        line[str(row["metric"])] = row["mean"]
        if row["metric"] == "rate_vs_laa":
            line["rate_vs_laa_ci_low"] = row["ci_low"]
            line["rate_vs_laa_ci_high"] = row["ci_high"]
    return list(table.values())


# ----------------------------------------------------------------------------- outputs
@dataclass(frozen=True, kw_only=True)
class DistanceFigure:
    """One metric versus distance, seen and held-out azimuth panels."""

    stem: str
    """File stem of the PNG and CSV."""
    metric: str
    """Metric of :func:`evaluate_methods`."""
    ylabel: str
    """y-axis label with its unit."""
    log_y: bool = False
    """Logarithmic y axis."""


FIGURES: tuple[DistanceFigure, ...] = (
    DistanceFigure(
        stem="rate_vs_distance", metric="rate_bps", ylabel="Transmission rate (bit/s)", log_y=True
    ),
    DistanceFigure(
        stem="relative_rate_vs_distance",
        metric="rate_vs_laa",
        ylabel="Rate / LAA's rate on the same task",
    ),
    DistanceFigure(
        stem="energy_vs_distance", metric="energy_j", ylabel="Flight energy of the swarm (J)"
    ),
    DistanceFigure(stem="reward_vs_distance", metric="reward", ylabel="Reward per agent"),
    DistanceFigure(stem="gain_vs_distance", metric="gain", ylabel="Array gain (linear)"),
    DistanceFigure(
        stem="violations_vs_distance",
        metric="violated_pairs",
        ylabel="UAV pairs closer than $d_{min}$ (decided)",
    ),
)
"""The figures of the study."""


def _write(
    config: GeneralisationConfig, scenario: Scenario, rows: list[Row], summary: list[Row], out: Path
) -> list[Path]:
    colors = {**palette_for([label_of(algo) for algo in COMPARED_LEARNERS]), **FORMATION_GREYS}
    low, high = (d / 1e3 for d in config.train_distance_range_m)
    seeds = max(
        (int(row["n_seeds"]) for row in rows if row["method"] not in FORMATION_GREYS), default=0
    )
    title = (
        f"Trained on BS {low:g}-{high:g} km, azimuths {_degrees(config.train_azimuth_range_rad)}"
        f"; N = {scenario.num_uavs}, {seeds} seeds per learner, "
        f"{config.tasks_per_distance} tasks per point, deterministic actions"
    )
    written = [
        save_table_csv(rows, out / "generalisation.csv"),
        save_table_csv(summary, out / "generalisation_summary.csv"),
    ]
    for figure in FIGURES:
        written.extend(
            plot_versus_distance(
                [row for row in rows if row["metric"] == figure.metric],
                out / f"{figure.stem}.png",
                ylabel=figure.ylabel,
                log_y=figure.log_y,
                shaded_m=config.train_distance_range_m,
                title=title,
                colors=colors,
            )
        )
    return written


@dataclass(frozen=True)
class GeneralisationResult:
    """What the study measured."""

    config: GeneralisationConfig
    """The study's config."""
    scenario: Scenario
    """The training scenario."""
    rows: list[Row]
    """:func:`distance_rows`."""
    summary: list[Row]
    """:func:`summary_rows`."""


_HEADLINE_COLUMNS = (
    Column("method", "method"),
    Column("azimuths", "azimuths"),
    Column("distances", "distance_band"),
    Column("from (km)", "distance_low_m", 1e-3, ".3g"),
    Column("to (km)", "distance_high_m", 1e-3, ".3g"),
    Column("rate / LAA", "rate_vs_laa", 1.0, ".4f"),
    Column("95 % CI", "rate_vs_laa_ci_low", 1.0, ".4f"),
    Column("", "rate_vs_laa_ci_high", 1.0, ".4f"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("energy / LAA", "energy_vs_laa", 1.0, ".4f"),
    Column("gain", "gain", 1.0, ".3f"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("violations", "violated_pairs", 1.0, ".2f"),
)


class Generalisation(Study[GeneralisationConfig, GeneralisationResult]):
    """Generalisation beyond the training tasks (module docstring)."""

    def grid(self, config: GeneralisationConfig) -> Grid:
        return Grid.of(learner_variants(config), config)

    def compute(
        self, config: GeneralisationConfig, runs: TrainedRuns, context: StudyContext
    ) -> GeneralisationResult:
        """Evaluate every method on the evaluation grid, in the scenario the runs train in."""
        scenario = runs.cell_config(LEARNER_KEYS[0]).scenario
        outcomes = evaluate_methods(config, runs.finished, scenario)
        return GeneralisationResult(
            config, scenario, distance_rows(config, outcomes), summary_rows(config, outcomes)
        )

    def write(self, result: GeneralisationResult, out_dir: Path) -> list[Path]:
        return _write(result.config, result.scenario, result.rows, result.summary, out_dir)

    def table(self, result: GeneralisationResult) -> str:
        config = result.config
        low, high = (d / 1e3 for d in config.train_distance_range_m)
        return (
            f"Trained on BS {low:g}-{high:g} km at azimuths "
            f"{_degrees(config.train_azimuth_range_rad)} "
            f"(held out: {_degrees(config.heldout_azimuth_range_rad)}); deterministic actions; per "
            "distance band the mean over seeds and tasks (rate / LAA's rate on the same task with "
            "its 95 % bootstrap CI):\n"
            + format_table(headline_rows(result.summary), _HEADLINE_COLUMNS)
        )


GENERALISATION = Generalisation(
    name="generalisation",
    description="HATRPO-UCB and MAPPO trained on BSs 1-10 km with a sector of azimuths held "
    "out, evaluated with LAA and RAA 0.5-20 km away at seen and held-out azimuths",
    presets=GENERALISATION_PRESETS,
)
"""Generalisation to unseen BS distances and azimuths."""


# ----------------------------------------------------------------------------- figures


def plot_versus_distance(
    rows: Rows,
    png_path: str | Path,
    *,
    ylabel: str,
    log_y: bool = False,
    shaded_m: tuple[float, float] | None = None,
    shaded_label: str = "training distances",
    legend_title: str = "mean over seeds and tasks, shaded: 95 % bootstrap CI",
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """A metric versus BS distance (log x, in km), one panel per ``panel`` (shared y axis), one
    line per method: the estimate with its confidence interval as a band.

    Args:
        rows: columns ``panel`` (panel title, e.g. the azimuth group), ``method``,
            ``distance_m`` [m], ``mean``, ``ci_low``, ``ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        ylabel: y-axis label with its unit.
        log_y: logarithmic y axis (ignored when an interval bound is not positive).
        shaded_m: ``(low, high)`` distance range shaded on every panel [m] (e.g. training's).
        shaded_label: legend label of the shaded range.
        legend_title: title of the legend (what the lines and bands are).
        title: figure title.
        colors: method -> colour; others take :data:`~uavcb.plotting.style.PALETTE` in order.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = methods_of(rows, "panel")
    methods = methods_of(rows)
    palette = colors_for(methods, colors)
    figure = new_figure(4.4 * max(len(panels), 1) + 0.8, 4.6)
    grid = figure.subplots(1, max(len(panels), 1), sharey=True, squeeze=False)[0]
    distance_km = [d / 1e3 for d in column(rows, "distance_m")]
    for axes, panel in zip(grid, panels, strict=False):
        gridded(axes)
        if shaded_m is not None:
            axes.axvspan(
                shaded_m[0] / 1e3,
                shaded_m[1] / 1e3,
                color="0.92",
                linewidth=0,
                zorder=0,
                label=shaded_label,
            )
        for index, method in enumerate(methods):
            mine = [row for row in rows if row["panel"] == panel and row["method"] == method]
            if not mine:
                continue
            km = [d / 1e3 for d in column(mine, "distance_m")]
            band_line(axes, km, mine, palette[method], index, method, marker="o", linewidth=1.6)
        axes.set_xscale("log")
        if distance_km:
            low, high = min(distance_km), max(distance_km)
            axes.set_xlim(low, high)
            log_ticks(axes.xaxis, [t for t in ROUND_TICKS if low <= t <= high])
        axes.set_xlabel("BS distance from the area centre (km)")
        axes.set_title(panel, fontsize=10)
    if log_y and rows and all(float(row["ci_low"]) > 0 for row in rows):
        grid[0].set_yscale("log")
    grid[0].set_ylabel(ylabel)
    handles, labels = grid[0].get_legend_handles_labels()
    legend = dict(zip(labels, handles, strict=True))
    width_in = 4.4 * max(len(panels), 1)
    return finish_figure(figure, rows, png_path, legend, width_in, title, legend_title, most=4)
