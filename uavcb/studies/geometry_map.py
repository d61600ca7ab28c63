"""Where does swarm geometry pay? A map over carrier frequency, hover error, loop and swarm size.

The position-error study answered at the paper's one band (2.4 GHz); everything there scales with
``k sigma`` and ``d / lambda``, so this study maps it: carrier frequencies ``bands_hz`` x hover
errors ``sigmas_m`` x synchronisation loops ``syncs`` x swarm sizes ``num_uavs``, on the same
seeded tasks at every point (docs/assumptions.md, "The geometry map's tasks": drawn once for the
largest swarm, the first N UAVs of each for smaller ones, the same BSs at every band).

At every point, each task's *expected* reward, gain, rate and flight energy (closed form,
:mod:`uavcb.physics.position`) of stay, LAA, the error-free global reference (optimised at
sigma = 0, then exposed to the error) and the robust global reference
(:func:`uavcb.optimise.robust.robust_references`: re-optimised for the expected reward at the
point, started also from the error-free one, its spreads and the neighbouring points' optima).
Reported in physical units: expected gain / N, expected rate gain over stay [%], flight energy
[kJ], and the references' shape (:func:`formation_shape`: spacings in lambda, extent, columns,
pairs closer than lambda / 2).

The boundary (:func:`boundary_sigma`): per band, loop and N the hover error sigma* beyond which
the robust reference gains less than ``pays_rate_pct`` rate over stay, with ``k sigma*``.

Learning where structure pays: at the bands ``learn_bands_hz`` with ``learn_num_uavs`` UAVs the
grid trains ``algos`` (``seeds`` seeds at each budget of ``learn_budgets``; the env trains at the
nominal positions); each run's deterministic decisions (a preference-conditioned run told the
default preference, energy scale 1, :func:`uavcb.evaluate.at_preference`) are deployed through
the C5 safety layer, scored under the hover error ``(learn_sigma_m, learn_sync)`` and reported
as % of the robust reference's reward there (95 % bootstrap over the runs x tasks scores of a
method and budget, :func:`uavcb.experiments.stats.interval_estimate`), next to whether the map
says the point qualifies (robust reference >= ``learn_rate_pct`` rate over stay).

Outputs (``OUT/``): ``geometry_map.csv`` (every point and method), ``geometry_map_<loop>.png/.csv``
(the phase diagram of each loop: sigma on x, band on y, colour = the robust reference's rate gain
over stay, the sigma* line), ``geometry_map_boundary.csv``, ``geometry_map_formations.png/.csv``
(reference formations at a few points), ``geometry_map_learning.csv`` and
``geometry_map_learned_formations.png/.csv`` (the best run's formation of each learner beside the
reference's).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from scipy.sparse.csgraph import connected_components

from uavcb.env.actions import ActionMap
from uavcb.env.core import ACTION_DIM, Task
from uavcb.evaluate import baseline_decisions, run_decisions
from uavcb.experiments.grid import BUDGETS, Grid, Variant, grid_cells
from uavcb.experiments.stats import interval_estimate
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import (
    TINY_GLOBAL_SEARCH,
    BatchObjective,
    GlobalSearchConfig,
    global_search,
    start_actions,
)
from uavcb.optimise.objective import Array, Evaluation
from uavcb.optimise.robust import (
    ERROR_FREE,
    ROBUST,
    ErrorPoint,
    decision_array,
    error_objective,
    robust_references,
)
from uavcb.physics.position import SYNC_LOOPS
from uavcb.plotting import Rows, new_figure, save_figure, save_table_csv
from uavcb.plotting.formations import plot_formations_top_view
from uavcb.registry import ALGORITHMS, label_of
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, check_positive

__all__ = [
    "GEOMETRY_MAP",
    "GEOMETRY_MAP_PRESETS",
    "GeometryMapConfig",
    "GeometryMapResult",
    "boundary_sigma",
    "formation_shape",
    "plot_phase_diagram",
    "point_neighbours",
]

START = "stay"
LAA = "LAA"
REFERENCES = (ERROR_FREE, ROBUST)
_SHAPE_KEYS = (
    "min_spacing_wl",
    "nearest_spacing_wl",
    "extent_m",
    "extent_wl",
    "columns",
    "sub_half_wavelength_pairs",
)


@dataclass(frozen=True, kw_only=True)
class GeometryMapConfig:
    """Grid of the map, its tasks and searches, and the learning points."""

    learn_budgets: tuple[str, ...] = ("quick", "paper")
    """Training budgets of the learners (keys of :data:`uavcb.experiments.grid.BUDGETS`), every
    run in the sweep folder of the first (:attr:`sweep_name`); a later budget's runs carry its
    overrides on top of the first's (so it must set every key the first sets)."""
    seeds: int = 3
    """Seeds 0 .. seeds - 1 of every learner and budget."""

    scenario: Scenario = field(default_factory=Scenario)
    """The scenario of every point but its band (``channel.carrier_frequency_hz``), swarm size
    (``num_uavs``) and hover error, which the map sets; trained runs use the paper's."""
    bands_hz: tuple[float, ...] = (433e6, 915e6, 2.4e9, 5.8e9)
    """Carrier frequencies of the map [Hz]."""
    sigmas_m: tuple[float, ...] = (0.0, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
    """Per-axis hover errors [m], increasing from 0 (log-spaced above it)."""
    syncs: tuple[str, ...] = SYNC_LOOPS
    """Synchronisation loops ('open', 'closed'; :mod:`uavcb.physics.position`)."""
    num_uavs: tuple[int, ...] = (8, 16, 32)
    """Swarm sizes N."""
    tasks: int = 4
    """Tasks T, the same at every point."""
    task_seed: int = 31415
    """Seed of the tasks."""
    global_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(
            budget=5_000,
            cluster_spacings_wavelengths=(0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 4.5, 5.0),
            centre_fractions=(0.0, 0.2, 0.5),
            random_starts=2,
            restarts=2,
            gradient_steps=150,
        )
    )
    """The error-free reference's search (per task, at every band and N)."""
    robust_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(
            budget=1_000,
            cluster_shapes=("plane",),
            cluster_spacings_wavelengths=(4.5,),
            centre_fractions=(0.0,),
            random_starts=0,
            restarts=2,
            de_share=0.1,
            de_population=16,
        )
    )
    """The robust reference's search at every point with sigma > 0 (per task)."""
    spreads: tuple[float, ...] = (1.25, 1.5, 2.0, 3.0, 5.0)
    """Scale factors of the error-free reference among the robust search's starts."""
    pays_rate_pct: float = 1.0
    """Rate gain of the robust reference over stay [%] below which geometry no longer pays."""
    learn_bands_hz: tuple[float, ...] = (915e6,)
    """Bands of the learning points (a subset of ``bands_hz``; empty = no learning)."""
    learn_num_uavs: int = 16
    """Swarm size of the learning points (one of ``num_uavs``)."""
    learn_sigma_m: float = 0.02
    """Hover error of the learning points [m] (one of ``sigmas_m``)."""
    learn_sync: str = "closed"
    """Loop of the learning points (one of ``syncs``)."""
    learn_rate_pct: float = 5.0
    """Rate gain of the robust reference over stay [%] that qualifies a learning point."""
    algos: tuple[str, ...] = ("hatrpo-ucb", "hatrpo-ucb-d", "hatrpo-ucb-pc")
    """Learners trained at each learning point (a preference-conditioned one deployed at
    ``learn_energy_scale``)."""
    learn_energy_scale: float = 1.0
    """Energy preference s (of E_ref) a preference-conditioned learner is told when deployed."""
    target_pct: float = 95.0
    """Target: a learner's reward as % of the robust reference's."""
    formation_sigmas_m: tuple[float, ...] = (0.0, 0.02)
    """Hover errors of the reference formations drawn (``learn_sync`` loop, ``learn_num_uavs``
    UAVs, every band, task 0)."""

    def __post_init__(self) -> None:
        check_int(self, "seeds", "tasks", "learn_num_uavs")
        check_int(self, "task_seed", minimum=0)
        check_positive(self, "pays_rate_pct", "learn_rate_pct", "target_pct", "learn_energy_scale")
        budgets = self.learn_budgets
        if (
            not budgets
            or len(set(budgets)) != len(budgets)
            or any(b not in BUDGETS for b in budgets)
        ):
            raise ValueError(
                f"learn_budgets must be distinct training budgets of {tuple(BUDGETS)}, "
                f"got {budgets}"
            )
        first = {item.partition("=")[0] for item in BUDGETS[budgets[0]].overrides}
        partial = [
            b for b in budgets if not first <= {i.partition("=")[0] for i in BUDGETS[b].overrides}
        ]
        if partial:
            raise ValueError(
                f"learn_budgets: {partial} do not set every key of the first budget "
                f"{budgets[0]!r} (its runs' sweep), got {budgets}"
            )
        sigmas = self.sigmas_m
        if len(sigmas) < 2 or not all(math.isfinite(s) and s >= 0 for s in sigmas):
            raise ValueError(f"sigmas_m must be >= 2 finite numbers >= 0, got {sigmas}")
        if list(sigmas) != sorted(set(sigmas)):
            raise ValueError(f"sigmas_m must increase, got {sigmas}")
        if not self.bands_hz or not all(math.isfinite(f) and f > 0 for f in self.bands_hz):
            raise ValueError(f"bands_hz must be frequencies > 0 [Hz], got {self.bands_hz}")
        if not self.num_uavs or not all(isinstance(n, int) and n >= 2 for n in self.num_uavs):
            raise ValueError(f"num_uavs must be integers >= 2, got {self.num_uavs}")
        if not self.syncs or any(sync not in SYNC_LOOPS for sync in self.syncs):
            raise ValueError(f"syncs must name loops of {SYNC_LOOPS}, got {self.syncs}")
        if not all(s >= 1 for s in self.spreads):
            raise ValueError(f"spreads must be factors >= 1, got {self.spreads}")
        for name, value, allowed in (
            ("learn_bands_hz", self.learn_bands_hz, self.bands_hz),
            ("formation_sigmas_m", self.formation_sigmas_m, sigmas),
        ):
            if any(v not in allowed for v in value):
                raise ValueError(f"{name} must be values of {allowed}, got {value}")
        members: tuple[tuple[str, object, tuple[object, ...]], ...] = (
            ("learn_num_uavs", self.learn_num_uavs, self.num_uavs),
            ("learn_sigma_m", self.learn_sigma_m, sigmas),
            ("learn_sync", self.learn_sync, self.syncs),
        )
        for name, item, choices in members:
            if item not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {item!r}")
        unknown = [algo for algo in self.algos if algo not in ALGORITHMS]
        if unknown:
            raise ValueError(f"algos must name registered algorithms, got {unknown}")

    @property
    def sweep_name(self) -> str:
        """The runs folder of every learner: ``reproduce-<first learning budget>``, shared with
        the other studies of that budget."""
        return f"reproduce-{self.learn_budgets[0]}"

    @property
    def points(self) -> list[ErrorPoint]:
        """The hover-error points of one band and N: loop by loop, sigma increasing."""
        return [(sigma, sync) for sync in self.syncs for sigma in self.sigmas_m]


GEOMETRY_MAP_PRESETS: dict[str, GeometryMapConfig] = {
    "tiny": GeometryMapConfig(
        learn_budgets=("tiny",),
        seeds=1,
        bands_hz=(433e6, 2.4e9),
        sigmas_m=(0.0, 0.01, 0.1),
        num_uavs=(2, 3),
        tasks=2,
        global_search=dataclasses.replace(
            TINY_GLOBAL_SEARCH, budget=300, restarts=1, cluster_shapes=("plane", "lattice")
        ),
        robust_search=GlobalSearchConfig(
            budget=100,
            cluster_shapes=("plane",),
            cluster_spacings_wavelengths=(4.5,),
            centre_fractions=(0.0,),
            random_starts=0,
            restarts=1,
            population=8,
            de_population=8,
        ),
        spreads=(1.5,),
        learn_bands_hz=(433e6,),
        learn_num_uavs=3,
        learn_sigma_m=0.01,
        formation_sigmas_m=(0.0, 0.01),
    ),
    "quick": GeometryMapConfig(),
    "paper": GeometryMapConfig(
        sigmas_m=(0.0, 0.001, 0.002, 0.003, 0.005, 0.007, 0.01, 0.015, 0.02, 0.03, 0.05)
        + (0.07, 0.1, 0.15, 0.2, 0.3, 0.5),
        tasks=12,
        global_search=GlobalSearchConfig(
            budget=30_000,
            cluster_spacings_wavelengths=(0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 4.5, 5.0, 5.5),
        ),
        robust_search=GlobalSearchConfig(budget=8_000, restarts=2),
    ),
}
"""Presets: ``tiny`` (tests: 2 bands, N = 2, 3, 3 sigmas, 2 tasks), ``quick`` (the full grid:
4 bands x 10 sigmas x 2 loops x N = 8, 16, 32 on 4 tasks; 5e3 evaluations per error-free and
1e3 per robust search; learning at 915 MHz, N = 16, 3 seeds at the quick and the paper budget)
and ``paper`` (17 sigmas, 12 tasks, 3e4 / 8e3 evaluations, the same learning)."""


@dataclass(frozen=True)
class GeometryMapResult:
    """The map, its boundary, the learning points and the formations drawn."""

    rows: list[Row]
    """Per band, N, loop, sigma and method: expected gain / N, rate gain over stay [%], reward,
    flight energy [kJ], violated pairs, the references' shape."""
    boundary: list[Row]
    """Per band, N and loop: sigma* and k sigma* of the robust reference and of the error-free
    formation, the robust reference's rate gain at sigma = 0 and at ``learn_sigma_m``, and its
    sub-lambda/2 pairs anywhere on the band's points."""
    learning: list[Row]
    """Per learning point, method and budget: reward as % of the robust reference (interval over
    the runs x tasks scores), rate gain over stay, energy, shape; whether the point qualifies."""
    formations: list[Row]
    """The reference formations drawn (positions relative to the centroid)."""
    learned_formations: list[Row]
    """The learning points' formations: the robust reference and each learner's best run at
    each budget."""
    config: GeometryMapConfig
    """The study's configuration."""


def point_neighbours(num_sigmas: int, num_syncs: int) -> list[list[int]]:
    """Per point of :attr:`GeometryMapConfig.points` (loop-major, sigma increasing) the indices
    of its neighbours: the next smaller and larger sigma of its loop, and the same sigma in the
    other loops."""
    neighbours = []
    for loop in range(num_syncs):
        for i in range(num_sigmas):
            mine = [loop * num_sigmas + j for j in (i - 1, i + 1) if 0 <= j < num_sigmas]
            mine += [other * num_sigmas + i for other in range(num_syncs) if other != loop]
            neighbours.append(mine)
    return neighbours


def boundary_sigma(
    sigmas_m: Sequence[float], gains_pct: Sequence[float], threshold: float
) -> float:
    """The hover error sigma* [m] at which ``gains_pct`` (one per increasing sigma) first falls
    below ``threshold``: interpolated linearly in log sigma between the last sigma at or above
    it and the first below it (linearly in sigma when that last one is 0).

    Returns 0 when the gain is below the threshold already at the first sigma (geometry never
    pays) and ``inf`` when it never falls below it on the grid.
    """
    gains = list(gains_pct)
    below = next((i for i, gain in enumerate(gains) if gain < threshold), None)
    if below is None:
        return math.inf
    if below == 0:
        return 0.0
    s0, s1 = sigmas_m[below - 1], sigmas_m[below]
    g0, g1 = gains[below - 1], gains[below]
    fraction = (g0 - threshold) / (g0 - g1)
    if s0 <= 0:
        return s0 + fraction * (s1 - s0)
    return math.exp(math.log(s0) + fraction * (math.log(s1) - math.log(s0)))


def formation_shape(positions_m: Array, wavelength_m: float, column_tolerance_m: float) -> Row:
    """The shape of one formation ``positions_m [N, 3]`` [m].

    Returns:
        ``min_spacing_wl`` (closest pair) and ``nearest_spacing_wl`` (median over UAVs of the
        distance to the nearest other) in wavelengths, ``extent_m`` / ``extent_wl`` (largest
        pairwise distance), ``columns`` (groups of UAVs linked by horizontal distances below
        ``column_tolerance_m``: vertical stacks count once) and ``sub_half_wavelength_pairs``
        (pairs closer than lambda / 2, where the closed-form gain's isotropic, uncoupled
        elements stop being a fair model; docs/assumptions.md).
    """
    positions = np.asarray(positions_m, dtype=np.float64)
    distance = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    off = ~np.eye(len(positions), dtype=bool)
    nearest = np.where(off, distance, np.inf).min(axis=-1)
    horizontal = np.linalg.norm(positions[:, None, :2] - positions[None, :, :2], axis=-1)
    columns, _ = connected_components(horizontal < column_tolerance_m, directed=False)
    return {
        "min_spacing_wl": float(nearest.min() / wavelength_m),
        "nearest_spacing_wl": float(np.median(nearest) / wavelength_m),
        "extent_m": float(distance.max()),
        "extent_wl": float(distance.max() / wavelength_m),
        "columns": int(columns),
        "sub_half_wavelength_pairs": int((distance[off] < wavelength_m / 2).sum() // 2),
    }


def _scenario(base: Scenario, band_hz: float, num_uavs: int) -> Scenario:
    channel = dataclasses.replace(base.channel, carrier_frequency_hz=band_hz)
    return base.with_(num_uavs=num_uavs, channel=channel)


def _subset(tasks: Task, num_uavs: int) -> Task:
    """The tasks with their first ``num_uavs`` UAVs (the same BSs)."""
    return Task(
        tasks.start_positions[:, :num_uavs], tasks.start_weights[:, :num_uavs], tasks.bs_position
    )


def _positions(actions: Array, scenario: Scenario) -> Array:
    """``[T, N, 3]`` target positions [m] of flat absolute actions ``[T, 4N]``."""
    formation = torch.as_tensor(actions).unflatten(-1, (-1, ACTION_DIM))
    return ActionMap(scenario).targets(formation)[0].numpy()


def _shapes(actions: Array, scenario: Scenario) -> Row:
    """Task means of :func:`formation_shape`."""
    shapes = [
        formation_shape(p, scenario.channel.wavelength, scenario.d_min_m / 2)
        for p in _positions(actions, scenario)
    ]
    return {key: float(np.mean([shape[key] for shape in shapes])) for key in _SHAPE_KEYS}


def _rate_gain_pct(evaluation: Evaluation, stay: Evaluation) -> Array:
    """``[T]`` rate gain over stay [%]."""
    return 100.0 * (evaluation.rate_bps / stay.rate_bps - 1.0)


def _variant_key(algo: str, band_hz: float, budget: str) -> str:
    return f"{algo}@{band_hz:g}@{budget}"


def _budget_overrides(algo: str, budget: str) -> tuple[str, ...]:
    """The run-config overrides of ``budget`` for ``algo`` (on top of the first budget's)."""
    return (*BUDGETS[budget].overrides, *BUDGETS[budget].algo_overrides.get(algo, ()))


def _band_label(band_hz: float) -> str:
    return f"{band_hz / 1e9:g} GHz" if band_hz >= 1e9 else f"{band_hz / 1e6:g} MHz"


def _formation_rows(label: str, actions: Array, scenario: Scenario) -> Rows:
    """Rows of one formation ``[4N]`` relative to its centroid, the panel named ``label`` with its
    shape (:func:`formation_shape`)."""
    positions = _positions(actions[None], scenario)[0]
    shape = formation_shape(positions, scenario.channel.wavelength, scenario.d_min_m / 2)
    panel = (
        f"{label}\nspacing {shape['min_spacing_wl']:.2f} lambda, extent {shape['extent_m']:.2g} m, "
        f"{shape['columns']} columns"
    )
    positions = positions - positions.mean(axis=0)
    weights = actions.reshape(-1, ACTION_DIM)[:, 3]
    return [
        {"panel": panel, "uav": i, "x_m": x, "y_m": y, "z_m": z, "weight": float(w)}
        for i, ((x, y, z), w) in enumerate(zip(positions.tolist(), weights, strict=True))
    ]


class GeometryMap(Study[GeometryMapConfig, GeometryMapResult]):
    """The geometry map (module docstring)."""

    def grid(self, config: GeometryMapConfig) -> Grid:
        first = BUDGETS[config.learn_budgets[0]]
        variants = [
            Variant(
                key=_variant_key(algo, band, budget),
                label=f"{label_of(algo)} ({_band_label(band)}, {budget})",
                algo=algo,
                overrides=(
                    *(() if budget == first.name else _budget_overrides(algo, budget)),
                    f"scenario.num_uavs={config.learn_num_uavs}",
                    f"scenario.channel.carrier_frequency_hz={band:g}",
                ),
            )
            for band in config.learn_bands_hz
            for budget in config.learn_budgets
            for algo in config.algos
        ]
        if not variants:
            return Grid.empty()
        cells = grid_cells(variants, first, config.seeds)
        return Grid(config.sweep_name, tuple(variants), cells)

    def compute(
        self, config: GeometryMapConfig, runs: TrainedRuns, context: StudyContext
    ) -> GeometryMapResult:
        base = config.scenario.with_(position_error_std_m=0.0)
        largest = base.with_(num_uavs=max(config.num_uavs))
        all_tasks = study_task_set(largest, config.tasks, config.task_seed)
        index = np.arange(config.tasks)
        points = config.points
        neighbours = point_neighbours(len(config.sigmas_m), len(config.syncs))
        rows: list[Row] = []
        robust_at: dict[tuple[float, int, float, str], Array] = {}
        for num_uavs in config.num_uavs:
            tasks = _subset(all_tasks, num_uavs)
            for band in config.bands_hz:
                scenario = _scenario(base, band, num_uavs)
                laa = baseline_decisions("laa", "formation", scenario, tasks, 1).actions
                fixed = {
                    START: start_actions(tasks, scenario).flatten(start_dim=-2).numpy(),
                    LAA: laa.reshape(config.tasks, -1),
                }
                searched = global_search(
                    BatchObjective(tasks, scenario), config.global_search, context.progress
                )
                fixed[ERROR_FREE] = decision_array(searched)
                robust = robust_references(
                    tasks,
                    scenario,
                    points,
                    fixed[ERROR_FREE],
                    config.robust_search,
                    neighbours=neighbours,
                    spreads=config.spreads,
                    progress=context.progress,
                )
                for point, robust_actions in zip(points, robust, strict=True):
                    robust_at[(band, num_uavs, point[0], point[1])] = robust_actions
                    objective = error_objective(tasks, scenario, point)
                    stay = objective(fixed[START], index)
                    for method, actions in (fixed | {ROBUST: robust_actions}).items():
                        evaluation = objective(actions, index)
                        rows.append(
                            {
                                "band_hz": band,
                                "wavelength_m": scenario.channel.wavelength,
                                "num_uavs": num_uavs,
                                "sync": point[1],
                                "sigma_m": point[0],
                                "k_sigma": 2 * math.pi * point[0] / scenario.channel.wavelength,
                                "method": method,
                                "gain_per_uav": float(evaluation.gain.mean() / num_uavs),
                                "rate_gain_pct": float(_rate_gain_pct(evaluation, stay).mean()),
                                "rate_bps": float(evaluation.rate_bps.mean()),
                                "reward": float(evaluation.reward.mean()),
                                "reward_over_stay": float((evaluation.reward - stay.reward).mean()),
                                "energy_kj": float(evaluation.total_energy_j.mean() / 1e3),
                                "violated_pairs": float(evaluation.violated_pairs.mean()),
                                **(
                                    _shapes(actions, scenario)
                                    if method in REFERENCES
                                    else dict.fromkeys(_SHAPE_KEYS, math.nan)
                                ),
                            }
                        )
        learning, learned = self._learning(config, runs, base, all_tasks, robust_at)
        formations = [
            row
            for band in config.bands_hz
            for sigma in config.formation_sigmas_m
            for row in _formation_rows(
                f"{_band_label(band)}, sigma = {100 * sigma:g} cm",
                robust_at[(band, config.learn_num_uavs, sigma, config.learn_sync)][0],
                _scenario(base, band, config.learn_num_uavs),
            )
        ]
        return GeometryMapResult(
            rows=rows,
            boundary=_boundary(rows, config),
            learning=learning,
            formations=formations,
            learned_formations=learned,
            config=config,
        )

    def _learning(
        self,
        config: GeometryMapConfig,
        runs: TrainedRuns,
        base: Scenario,
        all_tasks: Task,
        robust_at: dict[tuple[float, int, float, str], Array],
    ) -> tuple[list[Row], list[Row]]:
        """Each learning point: the runs deployed under its error, as % of the robust reference
        (reward, rate and energy over every run; the formation's shape, :func:`_shapes`, of the
        best run, the one drawn), and the formations of task 0 (the reference and each
        learner's best run)."""
        num_uavs, point = config.learn_num_uavs, (config.learn_sigma_m, config.learn_sync)
        tasks = _subset(all_tasks, num_uavs)
        index = np.arange(config.tasks)
        learning: list[Row] = []
        drawn: list[Row] = []
        finished = runs.finished
        for band in config.learn_bands_hz:
            scenario = _scenario(base, band, num_uavs)
            objective = error_objective(tasks, scenario, point)
            stay = objective(start_actions(tasks, scenario).flatten(start_dim=-2).numpy(), index)
            robust_actions = robust_at[(band, num_uavs, point[0], point[1])]
            robust = objective(robust_actions, index)
            qualifies = bool(_rate_gain_pct(robust, stay).mean() >= config.learn_rate_pct)
            common: Row = {
                "band_hz": band,
                "num_uavs": num_uavs,
                "sync": point[1],
                "sigma_m": point[0],
            }
            label = _band_label(band)
            drawn += _formation_rows(f"{ROBUST} ({label})", robust_actions[0], scenario)
            for budget, algo in itertools.product(config.learn_budgets, config.algos):
                run_dirs = finished.get(_variant_key(algo, band, budget), [])
                if not run_dirs:
                    continue
                decided = [
                    run_decisions(
                        label_of(algo),
                        Path(run_dir),
                        scenario,
                        tasks,
                        1,
                        energy_scale=config.learn_energy_scale,
                    ).actions
                    for run_dir in run_dirs
                ]
                scored = [objective(a.reshape(config.tasks, -1), index) for a in decided]
                percent = np.stack([100.0 * e.reward / robust.reward for e in scored])  # [S, K]
                interval = interval_estimate(percent)
                best = int(np.argmax(percent.mean(axis=-1)))
                flat = decided[best].reshape(config.tasks, -1)
                learning.append(
                    {
                        **common,
                        "method": label_of(algo),
                        "budget": budget,
                        **interval.columns("pct_of_robust"),
                        "n_runs": len(run_dirs),
                        "meets_target": bool(interval.estimate >= config.target_pct),
                        "rate_gain_pct": float(
                            np.mean([_rate_gain_pct(e, stay).mean() for e in scored])
                        ),
                        "energy_kj": float(
                            np.mean([e.total_energy_j.mean() for e in scored]) / 1e3
                        ),
                        "gain_per_uav": float(np.mean([e.gain.mean() for e in scored]) / num_uavs),
                        "qualifies": qualifies,
                        **_shapes(flat, scenario),
                    }
                )
                drawn += _formation_rows(
                    f"{label_of(algo)}, {budget} budget, seed {best} ({label})", flat[0], scenario
                )
            learning.append(
                {
                    **common,
                    "method": ROBUST,
                    "budget": "",
                    **dict.fromkeys(
                        ("pct_of_robust", "pct_of_robust_ci_low", "pct_of_robust_ci_high"), 100.0
                    ),
                    "n_runs": 0,
                    "meets_target": True,
                    "rate_gain_pct": float(_rate_gain_pct(robust, stay).mean()),
                    "energy_kj": float(robust.total_energy_j.mean() / 1e3),
                    "gain_per_uav": float(robust.gain.mean() / num_uavs),
                    "qualifies": qualifies,
                    **_shapes(robust_actions, scenario),
                }
            )
        return learning, drawn

    def write(self, result: GeometryMapResult, out_dir: Path) -> list[Path]:
        out_dir = Path(out_dir)
        config = result.config
        written = [save_table_csv(result.rows, out_dir / "geometry_map.csv")]
        for sync in config.syncs:
            written += plot_phase_diagram(
                [r for r in result.rows if r["sync"] == sync and r["method"] == ROBUST],
                [r for r in result.boundary if r["sync"] == sync],
                out_dir / f"geometry_map_{sync}.png",
                title=f"{sync} loop: expected rate gain of the robust reference over stay (%), "
                f"{config.tasks} tasks; line: sigma* (gain < {config.pays_rate_pct:g} %)",
            )
        written.append(save_table_csv(result.boundary, out_dir / "geometry_map_boundary.csv"))
        written += plot_formations_top_view(
            result.formations,
            out_dir / "geometry_map_formations.png",
            panel="panel",
            centred=True,
            title=f"Robust reference formations, task 0, N = {config.learn_num_uavs}, "
            f"{config.learn_sync} loop (relative to the centroid)",
        )
        if result.learning:
            written.append(save_table_csv(result.learning, out_dir / "geometry_map_learning.csv"))
            written += plot_formations_top_view(
                result.learned_formations,
                out_dir / "geometry_map_learned_formations.png",
                panel="panel",
                centred=True,
                title=f"Task 0 at sigma = {100 * config.learn_sigma_m:g} cm, {config.learn_sync} "
                "loop: the robust reference and each learner's best run (deployed)",
            )
        return written

    def table(self, result: GeometryMapResult) -> str:
        config = result.config
        text = (
            f"Where geometry pays: sigma* (robust reference < {config.pays_rate_pct:g} % rate "
            f"over stay), {config.tasks} tasks:\n"
            + format_table(result.boundary, _BOUNDARY_COLUMNS)
        )
        if result.learning:
            text += (
                f"\nLearning at sigma = {100 * config.learn_sigma_m:g} cm, "
                f"{config.learn_sync} loop, N = {config.learn_num_uavs} "
                "(% of the robust reference's reward):\n"
                + format_table(result.learning, _LEARNING_COLUMNS)
            )
        return text


def _boundary(rows: list[Row], config: GeometryMapConfig) -> list[Row]:
    """Per band, N and loop: sigma* of the robust reference and of the error-free formation
    (held fixed as the error grows: the physics alone, no re-optimisation, no energy trade), and
    the robust reference's rate gain at a few points."""
    boundary: list[Row] = []
    for num_uavs in config.num_uavs:
        for band in config.bands_hz:
            for sync in config.syncs:
                mine, fixed = (
                    [
                        r
                        for r in rows
                        if r["method"] == method
                        and r["band_hz"] == band
                        and r["num_uavs"] == num_uavs
                        and r["sync"] == sync
                    ]
                    for method in (ROBUST, ERROR_FREE)
                )
                gains = [float(r["rate_gain_pct"]) for r in mine]
                sigma_star = boundary_sigma(config.sigmas_m, gains, config.pays_rate_pct)
                fixed_star = boundary_sigma(
                    config.sigmas_m,
                    [float(r["rate_gain_pct"]) for r in fixed],
                    config.pays_rate_pct,
                )
                wavelength = float(mine[0]["wavelength_m"])
                at = {float(r["sigma_m"]): r for r in mine}
                boundary.append(
                    {
                        "band_hz": band,
                        "wavelength_m": wavelength,
                        "num_uavs": num_uavs,
                        "sync": sync,
                        "sigma_star_m": sigma_star,
                        "k_sigma_star": 2 * math.pi * sigma_star / wavelength,
                        "sigma_star_over_wavelength": sigma_star / wavelength,
                        "error_free_sigma_star_m": fixed_star,
                        "error_free_k_sigma_star": 2 * math.pi * fixed_star / wavelength,
                        "rate_gain_at_0_pct": gains[0],
                        "rate_gain_at_learn_sigma_pct": float(
                            at[config.learn_sigma_m]["rate_gain_pct"]
                        ),
                        "energy_at_learn_sigma_kj": float(at[config.learn_sigma_m]["energy_kj"]),
                        "min_spacing_at_0_wl": float(mine[0]["min_spacing_wl"]),
                        "columns_at_0": float(mine[0]["columns"]),
                        "sub_half_wavelength_points": sum(
                            float(r["sub_half_wavelength_pairs"]) > 0 for r in mine
                        ),
                    }
                )
    return boundary


def plot_phase_diagram(
    rows: Rows, boundary: Rows, png_path: str | Path, *, title: str | None = None
) -> tuple[Path, Path]:
    """The phase diagram of one loop: per swarm size a panel, hover error sigma (log, > 0) on x,
    band on y, colour = the robust reference's rate gain over stay [%] (value in each cell), and
    the boundary sigma* of each band joined by a line (an arrow at the edge where it lies off the
    grid; a dashed line: sigma* proportional to lambda through the middle band's, i.e. constant
    k sigma*).

    Args:
        rows: the robust reference's points: ``band_hz``, ``num_uavs``, ``sigma_m`` [m],
            ``rate_gain_pct``, ``wavelength_m``.
        boundary: ``band_hz``, ``num_uavs``, ``sigma_star_m`` [m], ``wavelength_m``.
        png_path: where to save the PNG; the CSV of ``rows`` goes beside it.
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    sizes = sorted({int(r["num_uavs"]) for r in rows})
    bands = sorted({float(r["band_hz"]) for r in rows})
    sigmas = sorted({float(r["sigma_m"]) for r in rows if float(r["sigma_m"]) > 0})
    logs = np.log10(sigmas)
    half = np.diff(logs).mean() / 2 if len(sigmas) > 1 else 0.5
    edges = 10 ** np.concatenate(([logs[0] - half], (logs[1:] + logs[:-1]) / 2, [logs[-1] + half]))
    values = [float(r["rate_gain_pct"]) for r in rows if float(r["sigma_m"]) > 0]
    top = max(max(values, default=1.0), 1.0)
    figure = new_figure(4.6 * len(sizes) + 1.2, 3.6)
    grid = figure.subplots(1, len(sizes), squeeze=False)[0]
    mesh = None
    for axes, size in zip(grid, sizes, strict=True):
        cells = np.full((len(bands), len(sigmas)), np.nan)
        for r in rows:
            if int(r["num_uavs"]) == size and float(r["sigma_m"]) > 0:
                cells[bands.index(float(r["band_hz"])), sigmas.index(float(r["sigma_m"]))] = float(
                    r["rate_gain_pct"]
                )
        mesh = axes.pcolormesh(
            edges, np.arange(len(bands) + 1) - 0.5, cells, cmap="viridis", vmin=0.0, vmax=top
        )
        for (b, s), value in np.ndenumerate(cells):
            axes.text(
                sigmas[s],
                b,
                f"{value:.0f}",
                ha="center",
                va="center",
                fontsize=5.5,
                color="white" if value < 0.6 * top else "black",
            )
        mine = {float(r["band_hz"]): r for r in boundary if int(r["num_uavs"]) == size}
        star = [
            (float(mine[band]["sigma_star_m"]), b)
            for b, band in enumerate(bands)
            if band in mine and 0 < float(mine[band]["sigma_star_m"]) < math.inf
        ]
        for b, band in enumerate(bands):  # off the grid: an arrow at the edge it lies beyond
            off = float(mine[band]["sigma_star_m"]) if band in mine else math.nan
            if off == math.inf or off == 0:
                edge, marker = (edges[-1], ">") if off == math.inf else (edges[0], "<")
                axes.plot([edge], [b], color="red", marker=marker, markersize=6, clip_on=False)
        if star:
            axes.plot(
                *zip(*star, strict=True),
                color="red",
                marker="o",
                markersize=3.5,
                linewidth=1.4,
                label=r"$\sigma^*$",
            )
            middle = star[len(star) // 2]
            wavelength = float(mine[bands[middle[1]]]["wavelength_m"])
            law = [middle[0] * float(mine[band]["wavelength_m"]) / wavelength for band in bands]
            axes.plot(
                law,
                range(len(law)),
                color="red",
                linestyle="--",
                linewidth=0.9,
                label=r"$k\sigma^*$ const.",
            )
        axes.set_xscale("log")
        axes.set_xlim(edges[0], edges[-1])
        axes.set_yticks(range(len(bands)), [_band_label(band) for band in bands])
        axes.set_xlabel(r"Hover error per axis $\sigma$ (m)")
        axes.set_title(f"N = {size}", fontsize=10)
    legend = {
        label: handle
        for axes in grid
        for handle, label in zip(*axes.get_legend_handles_labels(), strict=True)
    }
    if legend:  # no sigma* on the grid: nothing to label
        grid[-1].legend(legend.values(), legend.keys(), loc="upper right", fontsize=7)
    if mesh is not None:
        figure.colorbar(mesh, ax=list(grid), label="rate gain over stay (%)", shrink=0.9)
    if title:
        figure.suptitle(title, fontsize=9)
    return save_figure(figure, rows, png_path)


_BOUNDARY_COLUMNS = (
    Column("band (Hz)", "band_hz", 1.0, ".3g"),
    Column("N", "num_uavs"),
    Column("loop", "sync"),
    Column("sigma* (m)", "sigma_star_m", 1.0, ".3g"),
    Column("k sigma*", "k_sigma_star", 1.0, ".3f"),
    Column("error-free: sigma* (m)", "error_free_sigma_star_m", 1.0, ".3g"),
    Column("k sigma*", "error_free_k_sigma_star", 1.0, ".3f"),
    Column("rate gain at 0 (%)", "rate_gain_at_0_pct", 1.0, ".2f"),
    Column("at learn sigma (%)", "rate_gain_at_learn_sigma_pct", 1.0, ".2f"),
    Column("spacing at 0 (lambda)", "min_spacing_at_0_wl", 1.0, ".2f"),
)
_LEARNING_COLUMNS = (
    Column("band (Hz)", "band_hz", 1.0, ".3g"),
    Column("method", "method"),
    Column("budget", "budget"),
    Column("% of robust", "pct_of_robust", 1.0, ".2f"),
    Column("low", "pct_of_robust_ci_low", 1.0, ".2f"),
    Column("high", "pct_of_robust_ci_high", 1.0, ".2f"),
    Column("rate gain (%)", "rate_gain_pct", 1.0, "+.2f"),
    Column("energy (kJ)", "energy_kj", 1.0, ".2f"),
    Column("qualifies", "qualifies"),
    Column("meets target", "meets_target"),
)


GEOMETRY_MAP = GeometryMap(
    name="geometry-map",
    description="where swarm geometry pays: stay, LAA, error-free and robust global references "
    "over band x hover error x loop x N, the boundary sigma*, and learners where it pays",
    presets=GEOMETRY_MAP_PRESETS,
)
"""Beyond the paper: the geometry map."""
