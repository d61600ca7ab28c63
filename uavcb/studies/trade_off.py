"""The rate-energy trade-off for every preference (beyond the paper): one preference-conditioned
policy against specialists per energy weight, the robust reference and NSGA-II's fronts.

The paper's problem is bi-objective (UCBMOP, Sec. 3: maximise the rate, minimise the flight
energy) and answered for one scalarisation. This study trains the preference-conditioned
method (``hatrpo-ucb-pc``: one policy over E_ref x [0.25, 4],
:class:`~uavcb.env.features.PreferenceConfig`) and, at each energy scale s of
``energy_scales``, the specialists HATRPO-UCB and HATRPO-UCB-D
trained with ``env.reward.energy_scale=s``; then

1. **per scale** (:func:`~uavcb.experiments.comparison.compare_deployed`, with the reward at s):
   the conditioned policy told s, stay, LAA and the specialists, deployed through the C5 safety
   layer on the runs' evaluation set (reward per agent, violations after the layer) and on the
   optimality-gap tasks under a ``position_error_std_m`` hover error (expected reward, % of the
   robust global reference re-optimised at s, started from every method's decision);
2. **fronts** on the first ``pareto_tasks`` optimality-gap tasks, error-free and for the expected
   rate under the hover error: the conditioned policy's (rate, energy) points over
   ``front_preferences`` preferences (log-spaced over the range) against NSGA-II's front
   (seeded with the policy's decisions, so it is the best front known): the hypervolume ratio,
   the expected-utility loss and the decision latency (the policy's microseconds per task against
   NSGA-II's seconds).

Both measures of a front work in objectives normalised per task: ``f_rate = 1 - R / R_stay``
(R_stay the rate of staying, under the same error) and ``f_energy = E / (N E_ref)`` (N E_ref:
every UAV flying the box diagonal and climbing), both minimised. The hypervolume's reference
point is (0, 1): a point counts for the rate it gains over staying, up to that energy. The
expected utility averages ``max_p -(lambda f_rate(p) + (1 - lambda) f_energy(p))`` over
``utility_weights`` weights lambda uniform in [0, 1] (Zintgraf et al.'s expected utility metric);
its loss is NSGA-II's minus the policy's (in units of R_stay).

Outputs (``OUT/``): ``trade_off.csv`` (one row per method and scale), ``trade_off_tasks.csv``,
``trade_off_front_metrics.csv`` (per task, error level and seed: hypervolume ratio, utility
loss, latencies), ``trade_off_intervals.png/.csv`` (% of the robust reference per scale),
``trade_off_fronts.png/.csv`` (every point of both fronts), the learning curves
(``trade_off_reward.*``); the runner adds ``sources.csv`` and the config.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pymoo.indicators.hv import HV

from uavcb.env.core import UVAAEnv
from uavcb.env.features import PreferenceConfig
from uavcb.evaluate import at_preference, decision_latency_ms
from uavcb.experiments.comparison import ComparisonConfig, compare_deployed
from uavcb.experiments.grid import Grid, Variant
from uavcb.experiments.learning import CurveFigure, LearningResult, learning_result, write_curves
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import TINY_GLOBAL_SEARCH, BatchObjective, GlobalSearchConfig
from uavcb.optimise.nsga2 import NSGA2Config, ParetoFront, nsga2_front
from uavcb.optimise.robust import ROBUST
from uavcb.plotting import (
    FORMATION_GREYS,
    column,
    gridded,
    new_figure,
    palette_for,
    plot_interval_estimates,
    save_figure,
    save_table_csv,
)
from uavcb.registry import ALGORITHMS, get_algorithm, label_of
from uavcb.runs import DeterministicPolicy, baseline_like, load_policy
from uavcb.runs.config import TrainConfig
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int

__all__ = ["TARGETS", "TRADE_OFF", "TradeOff", "TradeOffConfig", "TradeOffResult"]

Array = NDArray[np.float64]

CONDITIONED = "hatrpo-ucb-pc"
"""The preference-conditioned method (registry name)."""

SPECIALISTS: tuple[str, ...] = ("hatrpo-ucb", "hatrpo-ucb-d")
"""The methods trained once per energy scale."""

BASELINES: tuple[str, ...] = ("stay", "laa")
"""Fixed references deployed at every scale (stay first: every difference is to it)."""

TARGETS: dict[str, str] = {
    "robust_pct": ">= 99 % of the robust global reference at every scale",
    "best_of_others": ">= the best of stay and the specialists at every scale (expected "
    "reward, within tie_tolerance)",
    "hypervolume": ">= 95 % of NSGA-II's robust front's hypervolume on every task",
}
"""The conditioned policy's targets (issue 22)."""

CURVES = CurveFigure(
    stem="trade_off_reward",
    metric="eval/reward",
    ylabel="Reward per agent (evaluation tasks)",
    title="The conditioned policy (preferences drawn per task) and the specialists",
)
"""Learning curves of every run (the conditioned one at its drawn preferences)."""


@dataclass(frozen=True, kw_only=True)
class TradeOffConfig(ComparisonConfig):
    """The scales, the specialists, the task sets and the fronts of the comparison."""

    energy_scales: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    """Energy scales s (of E_ref) at which specialists train and every method is scored."""
    specialists: tuple[str, ...] = SPECIALISTS
    """Registered methods trained once per scale."""
    front_preferences: int = 21
    """Preferences (log-spaced over the conditioned method's range) at which its front is
    drawn."""
    pareto_tasks: int = 3
    """Optimality-gap tasks (the first ones) whose fronts are compared."""
    nsga2: NSGA2Config = field(default_factory=lambda: NSGA2Config(budget=10_000))
    """NSGA-II's budget per task and error level."""
    utility_weights: int = 101
    """Weights lambda of the expected utility (uniform grid on [0, 1])."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int(self, "front_preferences", "utility_weights", minimum=2)
        check_int(self, "pareto_tasks", minimum=0)
        if self.pareto_tasks > self.gap_tasks:
            raise ValueError(
                f"pareto_tasks must be <= gap_tasks ({self.gap_tasks}), got {self.pareto_tasks}"
            )
        low, high = self.preference_range
        if not self.energy_scales or not all(low <= s <= high for s in self.energy_scales):
            raise ValueError(
                f"energy_scales must lie in the conditioned method's range [{low:g}, {high:g}], "
                f"got {tuple(self.energy_scales)}"
            )
        unknown = [
            name
            for name in self.specialists
            if name not in ALGORITHMS or not ALGORITHMS[name].trainable
        ]
        if unknown:
            raise ValueError(
                f"specialists must be trainable algorithms, got {unknown}; known: "
                f"{', '.join(sorted(n for n, spec in ALGORITHMS.items() if spec.trainable))}"
            )

    @property
    def preference_range(self) -> tuple[float, float]:
        """The conditioned method's range of energy scales."""
        env = get_algorithm(CONDITIONED).overrides["env"]["preference"]
        low, high = env["energy_scale_range"]
        return float(low), float(high)

    @property
    def variants(self) -> tuple[Variant, ...]:
        """The conditioned method, then every specialist at every scale."""
        return (
            Variant(key="conditioned", label=label_of(CONDITIONED), algo=CONDITIONED),
            *(
                Variant(
                    key=f"{algo}-x{scale:g}",
                    label=f"{label_of(algo)} x{scale:g}",
                    algo=algo,
                    overrides=(f"env.reward.energy_scale={scale}",),
                )
                for algo in self.specialists
                for scale in self.energy_scales
            ),
        )

    @property
    def preferences(self) -> Array:
        """``[P]`` the front's preferences, log-spaced over the conditioned range."""
        low, high = self.preference_range
        return np.geomspace(low, high, self.front_preferences)


TRADE_OFF_PRESETS: dict[str, TradeOffConfig] = {
    "tiny": TradeOffConfig(
        budget="tiny",
        seeds=2,
        energy_scales=(0.25, 4.0),
        specialists=("hatrpo-ucb-d",),
        gap_tasks=2,
        robust_search=TINY_GLOBAL_SEARCH,
        latency_repeats=2,
        front_preferences=3,
        pareto_tasks=1,
        nsga2=NSGA2Config(budget=200, population=20),
        utility_weights=11,
    ),
    "quick": TradeOffConfig(),
    "paper": TradeOffConfig(
        budget="paper",
        gap_tasks=32,
        robust_search=GlobalSearchConfig(budget=30_000),
        pareto_tasks=4,
        nsga2=NSGA2Config(budget=60_000, population=200),
    ),
}
"""Presets: ``tiny`` (tests: N = 3, two scales, one specialist), ``quick`` (N = 16, 200 epochs,
3 seeds, 12 optimality-gap tasks, 3 fronts) and ``paper`` (2000 epochs, 32 tasks, 4 fronts)."""


@dataclass(frozen=True)
class TradeOffResult:
    """What the study measured."""

    config: TradeOffConfig
    """The study's config."""
    rows: list[Row]
    """One row per method and scale (:func:`~uavcb.experiments.comparison.compare_deployed`'s
    columns and ``energy_scale``), the robust reference last at each scale."""
    tasks: list[Row]
    """Every seed of every method on every task, per scale."""
    fronts: list[Row]
    """Per front task, error level and seed: hypervolume ratio, utility loss, latencies."""
    points: list[Row]
    """Every point of the conditioned policy's and NSGA-II's fronts."""
    targets: dict[str, bool]
    """Which of :data:`TARGETS` hold."""
    learning: LearningResult
    """The grid's runs and learning curves."""


def _at_scale(reference: TrainConfig, scale: float) -> TrainConfig:
    """``reference`` scored with the reward at energy scale ``scale`` and no preference."""
    env = replace(
        reference.env,
        reward=replace(reference.env.reward, energy_scale=scale),
        preference=PreferenceConfig(),
    )
    return replace(reference, env=env)


def _normalised(rate: Array, energy: Array, stay_rate: Array, energy_ref_j: float) -> Array:
    """``[..., 2]`` (1 - R / R_stay, E / (N E_ref)) of points (module docstring)."""
    return np.stack((1.0 - rate / stay_rate, energy / energy_ref_j), axis=-1)


def _expected_utility(points: Array, weights: Array) -> float:
    """Mean over ``weights`` lambda of the best ``-(lambda f_rate + (1 - lambda) f_energy)``."""
    utilities = -(
        points[None, :, 0] * weights[:, None] + points[None, :, 1] * (1 - weights[:, None])
    )
    return float(utilities.max(axis=1).mean())


def _front_metrics(ours: Array, best: Array, feasible: Array, weights: Array) -> Row:
    """Hypervolume (reference point (0, 1)) of the policy's C5-feasible normalised points
    ``ours [P, 2]`` and of NSGA-II's front ``best [K, 2]``, their ratio, and the expected-utility
    loss over ``weights`` (module docstring)."""
    indicator = HV(ref_point=np.array([0.0, 1.0]))
    front_hv = float(indicator(best))
    ours_hv = float(indicator(ours[feasible])) if feasible.any() else 0.0
    ours_utility = _expected_utility(ours[feasible], weights) if feasible.any() else -math.inf
    return {
        "hypervolume_nsga2": front_hv,
        "hypervolume_policy": ours_hv,
        "hypervolume_ratio_pct": 100.0 * ours_hv / front_hv if front_hv > 0 else math.nan,
        "utility_loss": _expected_utility(best, weights) - ours_utility,
    }


def _point_rows(
    task: int,
    sigma: float,
    source: str,
    scales: Array | Sequence[float],
    rate: Array,
    energy: Array,
) -> list[Row]:
    return [
        {
            "task": task,
            "sigma_m": sigma,
            "source": source,
            "energy_scale": float(scale),
            "rate_bps": float(r),
            "energy_j": float(e),
        }
        for scale, r, e in zip(scales, rate, energy, strict=True)
    ]


def _front_rows(
    config: TradeOffConfig,
    reference: TrainConfig,
    policies: Sequence[DeterministicPolicy],
    progress: bool,
) -> tuple[list[Row], list[Row]]:
    """The conditioned policy's fronts against NSGA-II's (module docstring, item 2)."""
    scenario = reference.scenario
    tasks = study_task_set(
        Scenario(num_uavs=scenario.num_uavs), config.gap_tasks, config.gap_task_seed
    ).map(lambda tensor: tensor[: config.pareto_tasks])
    env_config = replace(_at_scale(reference, 1.0).env, enforce_separation=False)
    preferences = config.preferences
    weights = np.linspace(0.0, 1.0, config.utility_weights)
    index = np.arange(config.pareto_tasks)
    energy_ref_j = scenario.num_uavs * float(
        UVAAEnv(scenario, config=env_config).reward_norms.energy_j
    )
    # what the policies decide and how fast does not depend on the error they are scored under
    stay_actions = baseline_like("stay", reference).absolute_actions(tasks).flatten(-2).numpy()
    decided = np.stack(
        [
            [
                at_preference(policy, float(s))
                .absolute_actions(tasks, deployed=True)
                .flatten(-2)
                .numpy()
                for s in preferences
            ]
            for policy in policies
        ]
    )  # [seeds, P, T, 4N]
    latency_us = [
        1e3
        * decision_latency_ms(
            policy, policy.make_env(config.pareto_tasks, seed=0), config.latency_repeats
        )["latency_ms_per_task_batched"]
        for policy in policies
    ]
    rows: list[Row] = []
    points: list[Row] = []
    for sigma in (0.0, config.position_error_std_m):
        erring = scenario.with_(position_error_std_m=sigma, position_sync=config.position_sync)
        objective = BatchObjective(tasks, erring, env_config)
        stay_rate = objective(stay_actions, index).rate_bps
        initial = decided[0].transpose(1, 0, 2)  # seed 0's decisions per task: [T, P, 4N]
        fronts: list[ParetoFront] = nsga2_front(objective, config.nsga2, progress, initial)
        for seed, per_preference in enumerate(decided):
            flat = per_preference.transpose(1, 0, 2).reshape(-1, objective.dimension)
            scored = objective(flat, np.repeat(index, len(preferences)))
            for task, front in enumerate(fronts):
                mine = slice(task * len(preferences), (task + 1) * len(preferences))
                rate, energy = scored.rate_bps[mine], scored.total_energy_j[mine]
                feasible = scored.violated_pairs[mine] == 0
                best = _normalised(
                    front.rate_bps, front.total_energy_j, stay_rate[task], energy_ref_j
                )
                ours = _normalised(rate, energy, stay_rate[task], energy_ref_j)
                rows.append(
                    {
                        "task": task,
                        "sigma_m": sigma,
                        "seed": seed,
                        **_front_metrics(ours, best, feasible, weights),
                        "policy_latency_us_per_task": latency_us[seed],
                        "nsga2_s_per_task": front.wall_time_s,
                        "nsga2_points": len(front.rate_bps),
                        "policy_violations": int((~feasible).sum()),
                    }
                )
                source = f"{label_of(CONDITIONED)} s{seed}"
                points += _point_rows(task, sigma, source, preferences, rate, energy)
                if seed == 0:
                    nan = [math.nan] * len(front.rate_bps)
                    points += _point_rows(
                        task, sigma, "NSGA-II", nan, front.rate_bps, front.total_energy_j
                    )
    return rows, points


def _best_of_others(rows: Sequence[Row]) -> float:
    """The best expected reward of stay and the specialists among one scale's ``rows``."""
    return max(
        float(row["expected_reward"])
        for row in rows
        if row["kind"] == "specialist" or row["method"] == label_of("stay")
    )


def trade_off_result(
    config: TradeOffConfig, runs: TrainedRuns, context: StudyContext
) -> TradeOffResult:
    """Deploy every method at every scale and compare the fronts (module docstring)."""
    learning = learning_result((CURVES,), runs)
    finished = learning.runs
    first = runs.first_config()
    conditioned = [load_policy(run_dir) for run_dir in finished.get("conditioned", [])]
    if first is None or not conditioned:
        return TradeOffResult(config, [], [], [], [], {}, learning)
    label = label_of(CONDITIONED)
    rows: list[Row] = []
    task_rows: list[Row] = []
    met = {"robust_pct": True, "best_of_others": True}
    for scale in config.energy_scales:
        reference = _at_scale(first, scale)
        methods: dict[str, tuple[str, list[DeterministicPolicy]]] = {
            label_of(name): ("baseline", [baseline_like(name, reference)]) for name in BASELINES
        }
        for algo in config.specialists:
            run_dirs = finished.get(f"{algo}-x{scale:g}", [])
            if run_dirs:
                methods[label_of(algo)] = ("specialist", [load_policy(d) for d in run_dirs])
        methods[label] = ("conditioned", conditioned)
        comparison = compare_deployed(methods, reference, config, context.progress)
        at_scale = [{"energy_scale": scale, **row} for row in comparison.rows]
        ours = next(row for row in at_scale if row["method"] == label)
        met["robust_pct"] &= float(ours["robust_pct"]) >= 99.0
        best_other = _best_of_others(at_scale) - config.tie_tolerance
        met["best_of_others"] &= float(ours["expected_reward"]) >= best_other
        rows += at_scale
        task_rows += [{"energy_scale": scale, **row} for row in comparison.tasks]
    fronts, points = (
        _front_rows(config, first, conditioned, context.progress)
        if config.pareto_tasks
        else ([], [])
    )
    robust_fronts = [row for row in fronts if float(row["sigma_m"]) > 0]
    met["hypervolume"] = bool(robust_fronts) and all(
        float(row["hypervolume_ratio_pct"]) >= 95.0 for row in robust_fronts
    )
    return TradeOffResult(config, rows, task_rows, fronts, points, met, learning)


# ----------------------------------------------------------------------------- outputs
def _interval_rows(rows: Sequence[Row], config: TradeOffConfig) -> list[Row]:
    sigma = f"{config.position_error_std_m * 100:g} cm"
    return [
        {
            "panel": f"E_ref x{row['energy_scale']:g}: % of the robust reference ({sigma})",
            "method": row["method"],
            "estimate": row["robust_pct"],
            "ci_low": row["robust_pct_ci_low"],
            "ci_high": row["robust_pct_ci_high"],
        }
        for row in rows
        if row["method"] != ROBUST
    ]


def plot_fronts(points: Sequence[Row], path: Path, title: str) -> list[Path]:
    """One panel per front task and error level: NSGA-II's front and the policy's points."""
    keys = sorted({(int(row["task"]), float(row["sigma_m"])) for row in points})
    figure = new_figure(3.6 * len(keys), 3.4)
    axes = [gridded(ax) for ax in np.atleast_1d(figure.subplots(1, len(keys)))]
    for ax, (task, sigma) in zip(axes, keys, strict=True):
        mine = [row for row in points if row["task"] == task and row["sigma_m"] == sigma]
        front = sorted(
            (r for r in mine if r["source"] == "NSGA-II"), key=lambda r: float(r["energy_j"])
        )
        ax.plot(
            np.array(column(front, "energy_j")) / 1e3,
            np.array(column(front, "rate_bps")) / 1e6,
            color="black",
            lw=1.2,
            label="NSGA-II",
        )
        policy = [r for r in mine if r["source"] != "NSGA-II"]
        ax.scatter(
            np.array(column(policy, "energy_j")) / 1e3,
            np.array(column(policy, "rate_bps")) / 1e6,
            c=np.log(column(policy, "energy_scale")),
            cmap="viridis",
            s=14,
            label=label_of(CONDITIONED),
        )
        ax.set_title(f"task {task}, sigma {sigma * 100:g} cm", fontsize=9.5)
        ax.set_xlabel("Flight energy (kJ)")
        ax.set_ylabel("Rate (Mbit/s)" if sigma == 0 else "Expected rate (Mbit/s)")
    axes[0].legend(fontsize=8)
    figure.suptitle(title, fontsize=10)
    return list(save_figure(figure, points, path))


_COLUMNS = (
    Column("E_ref x", "energy_scale", 1.0, "g"),
    Column("method", "method"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("vs stay", "reward_vs_stay", 1.0, "+.3f"),
    Column("flown viol.", "violated_pairs", 1.0, ".2f"),
    Column("energy (kJ)", "energy_kj", 1.0, ".2f"),
    Column("expected", "expected_reward", 1.0, ".2f"),
    Column("% robust", "robust_pct", 1.0, ".2f"),
    Column("95 % CI", "robust_pct_ci_low", 1.0, ".2f"),
    Column("", "robust_pct_ci_high", 1.0, ".2f"),
)

_FRONT_COLUMNS = (
    Column("task", "task"),
    Column("sigma (m)", "sigma_m", 1.0, "g"),
    Column("seed", "seed"),
    Column("HV ratio (%)", "hypervolume_ratio_pct", 1.0, ".1f"),
    Column("EU loss", "utility_loss", 1.0, ".4f"),
    Column("policy us/task", "policy_latency_us_per_task", 1.0, ".1f"),
    Column("NSGA-II s/task", "nsga2_s_per_task", 1.0, ".2f"),
)


class TradeOff(Study[TradeOffConfig, TradeOffResult]):
    """The rate-energy trade-off for every preference (module docstring)."""

    def grid(self, config: TradeOffConfig) -> Grid:
        return Grid.of(config.variants, config)

    def compute(
        self, config: TradeOffConfig, runs: TrainedRuns, context: StudyContext
    ) -> TradeOffResult:
        return trade_off_result(config, runs, context)

    def write(self, result: TradeOffResult, out_dir: Path) -> list[Path]:
        written = write_curves((CURVES,), result.learning, out_dir)
        if not result.rows:
            return written
        written.append(save_table_csv(result.rows, out_dir / "trade_off.csv"))
        written.append(save_table_csv(result.tasks, out_dir / "trade_off_tasks.csv"))
        methods = sorted({str(row["method"]) for row in result.rows} - set(FORMATION_GREYS))
        written.extend(
            plot_interval_estimates(
                _interval_rows(result.rows, result.config),
                out_dir / "trade_off_intervals.png",
                title="One policy for every energy weight: % of the robust reference\n"
                "mean over seeds and tasks, 95 % CI",
                colors={**palette_for(methods), **FORMATION_GREYS},
            )
        )
        if result.fronts:
            written.append(save_table_csv(result.fronts, out_dir / "trade_off_front_metrics.csv"))
            written.extend(
                plot_fronts(
                    result.points,
                    out_dir / "trade_off_fronts.png",
                    title=f"{label_of(CONDITIONED)} over {result.config.front_preferences} "
                    "preferences (colour: log E_ref scale) against NSGA-II",
                )
            )
        return written

    def table(self, result: TradeOffResult) -> str:
        if not result.rows:
            return "no finished run of the conditioned method"
        config = result.config
        lines = [
            f"Every method at every energy scale, deployed (reward, violations on the evaluation "
            f"set) and on {config.gap_tasks} optimality-gap tasks under a "
            f"{config.position_error_std_m:g} m hover error ({config.position_sync} loop: "
            "expected reward, % of the robust reference); mean over seeds and tasks:",
            format_table(result.rows, _COLUMNS),
        ]
        if result.fronts:
            lines += [
                "Fronts: the conditioned policy against NSGA-II (hypervolume ratio, "
                "expected-utility loss in units of stay's rate):",
                format_table(result.fronts, _FRONT_COLUMNS),
            ]
        lines.append(
            f"{label_of(CONDITIONED)} targets: "
            + "; ".join(
                f"{text}: {'met' if result.targets.get(name) else 'not met'}"
                for name, text in TARGETS.items()
            )
        )
        return "\n".join(lines)


TRADE_OFF = TradeOff(
    name="trade-off",
    description="the rate-energy trade-off for every preference: one preference-conditioned "
    "policy (hatrpo-ucb-pc) against specialists per energy weight, stay, LAA, the robust "
    "reference and NSGA-II's fronts",
    presets=TRADE_OFF_PRESETS,
)
"""The preference-conditioned comparison (issue 22)."""
