"""Reward-scale sensitivity (beyond the paper): which normalisation gives the paper's picture?

The paper does not state the scales of its reward terms (Eq. 13-14); uavcb's defaults are
:class:`~uavcb.env.features.RewardConfig`'s. Its :attr:`~RewardConfig.energy_scale`,
:attr:`~RewardConfig.to_bs_scale` and :attr:`~RewardConfig.cohesion_scale` multiply them
(E_ref, the U2B distance scale D_box and the U2U scale kappa = N D_box). This study varies one
factor at a time around the default (``energy_scales``, then ``to_bs_scales`` and
``cohesion_scales`` at the default energy scale) and, for each setting, on the optimality-gap
study's seeded tasks (:func:`uavcb.experiments.tasks.study_task_set`), scores under that
setting's reward:

* the global reference (:func:`uavcb.optimise.global_search`, the learners' decisions
  among its starts, so it is at least as good as each);
* stay (the start formation) and LAA;
* the learners (``learners``) trained with that reward (one sweep, ``reproduce-<budget>``:
  resumable, shared by ``uavcb reproduce all``), deployed through the C5 safety layer.

Each decided formation gets a *kind* (:func:`formation_kinds`): ``stay`` when the UAVs fly on
average less than ``stay_m``; else ``gather`` when the centroid moves at least
``gather_fraction`` of its distance to the reference point (the box point nearest the BS) toward
it; else ``cluster`` when the spread (RMS distance to the centroid) shrinks to
``cluster_spread`` of the start's or the gain exceeds ``cluster_gain_per_n`` x N (the cross
terms of a compact array); else ``other``. A setting reproduces the paper's qualitative picture
when the global optimum's modal kind is ``gather`` and HATRPO-UCB flies the least energy of the
learners and LAA (``paper_picture``).

Outputs (``OUT/``): ``reward_scale.png/.csv`` (per setting and method: reward, rate, energy,
approach, spread, G/N and the kind counts), ``reward_scale_tasks.csv`` (every method on every
task), ``reward_scale_settings.csv`` (per setting the answer) and (by the runner)
``reward_scale_config.json``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uavcb.env.core import EnvConfig, Task
from uavcb.env.features import RewardConfig
from uavcb.evaluate import baseline_decisions, run_decisions
from uavcb.experiments.grid import Grid, GridConfig, Variant
from uavcb.experiments.stats import summary_row
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import (
    TINY_GLOBAL_SEARCH,
    BatchObjective,
    Evaluation,
    GlobalSearchConfig,
    global_search,
    start_actions,
)
from uavcb.plotting import (
    Rows,
    colors_for,
    gridded,
    methods_of,
    new_figure,
    save_figure,
    save_table_csv,
)
from uavcb.registry import label_of
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, check_positive

__all__ = [
    "KINDS",
    "RewardScaleConfig",
    "REWARD_SCALE_PRESETS",
    "RewardScaleResult",
    "ScaleSetting",
    "formation_kinds",
    "reward_scale_result",
    "training_variants",
    "REWARD_SCALE",
]

Array = NDArray[np.float64]
KINDS = ("stay", "gather", "cluster", "other")
"""Formation kinds, in the order :func:`formation_kinds` tests them."""
GLOBAL = "global"
"""Label of the global reference."""
START = "stay"
LAA = "laa"
_PAPER_LEARNER = "hatrpo-ucb"
"""The learner the paper finds the most energy-efficient."""


@dataclass(frozen=True)
class ScaleSetting:
    """One reward normalisation: the three scale factors and a short name."""

    key: str
    """``default``, ``E_ref x0.25``, ``U2B x4``, ..."""
    reward: RewardConfig
    """The reward with the setting's factors."""

    @property
    def overrides(self) -> tuple[str, ...]:
        """Run-config overrides that train with this reward."""
        return tuple(
            f"env.reward.{name}={getattr(self.reward, name)}"
            for name in ("energy_scale", "to_bs_scale", "cohesion_scale")
        )


_FACTORS = (("energy_scale", "E_ref"), ("to_bs_scale", "U2B"), ("cohesion_scale", "U2U"))


@dataclass(frozen=True, kw_only=True)
class RewardScaleConfig(GridConfig):
    """Scale grid, tasks, learners, training budget, search and kind thresholds."""

    num_uavs: int = 16
    """Swarm size N (the training budget's must match: 16 for quick/paper, 3 for tiny)."""
    tasks: int = 12
    """Evaluation tasks T (the optimality-gap study's, from ``task_seed``)."""
    task_seed: int = 31415
    """Seed of the evaluation tasks."""
    energy_scales: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)
    """Factors of E_ref (U2B and U2U at their defaults) [-]."""
    to_bs_scales: tuple[float, ...] = (0.25, 4.0)
    """Factors of the U2B scale D_box (the others at 1) [-]."""
    cohesion_scales: tuple[float, ...] = (0.25, 4.0)
    """Factors of the U2U scale kappa (the others at 1) [-]."""
    learners: tuple[str, ...] = ("hatrpo-ucb", "mappo")
    """Registered algorithms trained with every setting's reward."""
    train_overrides: tuple[str, ...] = ()
    """Extra run-config overrides of every training run (e.g. ``epochs=100``, a reduced
    budget; named in the table)."""
    seeds: int = 1
    """Training seeds per learner and setting (0 .. seeds - 1)."""
    global_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(
            budget=3_000,
            cluster_spacings_wavelengths=(4.0, 4.5, 5.0),
            centre_fractions=(0.0, 0.2, 0.35, 0.5),
            restarts=2,
            gradient_steps=100,
        )
    )
    """The global reference's search (per task and setting)."""
    stay_m: float = 1.0
    """Mean flight distance per UAV below which a formation is ``stay`` [m]."""
    gather_fraction: float = 0.1
    """Fraction of its distance to the reference point the centroid must cover toward it for
    ``gather`` [-]."""
    cluster_spread: float = 0.5
    """Spread (RMS distance to the centroid) relative to the start's at or below which a
    formation is a ``cluster`` [-]."""
    cluster_gain_per_n: float = 1.05
    """Gain per UAV G / N at or above which a formation is a ``cluster`` [-]."""

    def __post_init__(self) -> None:
        check_int(self, "num_uavs", minimum=2)
        super().__post_init__()
        check_int(self, "tasks")
        check_int(self, "task_seed", minimum=0)
        check_positive(self, "stay_m", "gather_fraction", "cluster_spread", "cluster_gain_per_n")
        for name in ("energy_scales", "to_bs_scales", "cohesion_scales"):
            values = getattr(self, name)
            if not all(np.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"{name} must be finite numbers > 0, got {values}")
        if not self.energy_scales:
            raise ValueError("energy_scales must not be empty")
        if not self.learners:
            raise ValueError("learners must name at least one algorithm")
        for item in self.train_overrides:
            if "=" not in item:
                raise ValueError(f"train_overrides must look like key=value, got {item!r}")

    @property
    def scenario(self) -> Scenario:
        """The paper scenario with ``num_uavs`` UAVs."""
        return Scenario(num_uavs=self.num_uavs)

    @property
    def settings(self) -> tuple[ScaleSetting, ...]:
        """Every setting: the energy factors, then U2B and U2U at E_ref x1 (1 = ``default``)."""
        grids = (self.energy_scales, self.to_bs_scales, self.cohesion_scales)
        settings: list[ScaleSetting] = []
        for position, ((_, short), values) in enumerate(zip(_FACTORS, grids, strict=True)):
            for value in values:
                key = "default" if value == 1.0 else f"{short} x{value:g}"
                factors = [1.0, 1.0, 1.0]
                factors[position] = float(value)
                energy, to_bs, cohesion = factors
                reward = RewardConfig(
                    energy_scale=energy, to_bs_scale=to_bs, cohesion_scale=cohesion
                )
                if all(s.key != key for s in settings):
                    settings.append(ScaleSetting(key, reward))
        return tuple(settings)


REWARD_SCALE_PRESETS: dict[str, RewardScaleConfig] = {
    "tiny": RewardScaleConfig(
        num_uavs=3,
        tasks=3,
        energy_scales=(1.0, 4.0),
        to_bs_scales=(0.25,),
        cohesion_scales=(),
        budget="tiny",
        global_search=TINY_GLOBAL_SEARCH,
    ),
    "quick": RewardScaleConfig(seeds=3),
    "paper": RewardScaleConfig(
        tasks=32,
        budget="paper",
        seeds=3,
        global_search=GlobalSearchConfig(budget=30_000, restarts=4),
    ),
}
"""Presets: ``tiny`` (tests, N = 3, 3 settings), ``quick`` (N = 16, 12 tasks, 9 settings, 3
seeds per learner and setting at the full quick budget, 200 epochs x 200 tasks; 3e3 search
evaluations per task; ~15 min on this machine) and ``paper`` (32 tasks, the paper budget,
3 seeds)."""


# ----------------------------------------------------------------------------- kinds
def formation_kinds(
    actions: Array, tasks: Task, gain: Array, scenario: Scenario, config: RewardScaleConfig
) -> tuple[list[str], dict[str, Array]]:
    """The kind of every decided formation and the measures it is decided from.

    Args:
        actions: ``[T, N, 4]`` decided actions in [0, 1].
        tasks: the T tasks (start positions ``[T, N, 3]`` [m], BS ``[T, 3]`` [m]).
        gain: ``[T]`` linear gain of the decided formations.

    Returns:
        ``(kinds, measures)``: ``kinds[t]`` one of :data:`KINDS`; ``measures`` of ``[T]``
        arrays: ``flown_m`` (mean flight distance per UAV [m]), ``approach`` (fraction of the
        centroid's distance to the reference point covered toward it), ``spread_ratio``
        (decided over start RMS distance to the centroid) and ``gain_per_n`` (G / N).
    """
    low, high = np.asarray(scenario.box_low), np.asarray(scenario.box_high)
    start = tasks.start_positions.cpu().numpy()
    positions = low + actions[..., :3] * (high - low)
    reference = np.clip(tasks.bs_position.cpu().numpy(), low, high)
    before, after = start.mean(axis=1), positions.mean(axis=1)
    distance = np.linalg.norm(before - reference, axis=-1)
    approach = (distance - np.linalg.norm(after - reference, axis=-1)) / distance

    def spread(points: Array) -> Array:
        return np.sqrt(((points - points.mean(axis=1, keepdims=True)) ** 2).sum(-1).mean(-1))

    measures = {
        "flown_m": np.linalg.norm(positions - start, axis=-1).mean(axis=-1),
        "approach": approach,
        "spread_ratio": spread(positions) / spread(start),
        "gain_per_n": gain / scenario.num_uavs,
    }
    kinds = [
        "stay"
        if flown < config.stay_m
        else "gather"
        if toward >= config.gather_fraction
        else "cluster"
        if ratio <= config.cluster_spread or per_n >= config.cluster_gain_per_n
        else "other"
        for flown, toward, ratio, per_n in zip(*measures.values(), strict=True)
    ]
    return kinds, measures


# ----------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class RewardScaleResult:
    """Every method under every setting."""

    rows: list[Row]
    """Per setting and method: reward (mean, ci_low, ci_high over tasks), rate_bps, energy_j,
    gain, violated_pairs, the kind measures' means, ``kind`` (modal) and ``<kind>_tasks``
    (tasks x seeds of that kind)."""
    tasks: list[Row]
    """Per setting, method, seed and task: reward, rate_bps, energy_j, gain, kind, measures."""
    settings: list[Row]
    """Per setting: the global optimum's kind, the least-energy method among learners and LAA
    and ``paper_picture`` (1 when the optimum gathers and HATRPO-UCB flies the least)."""
    config: RewardScaleConfig
    """The study's configuration."""


def training_variants(config: RewardScaleConfig) -> tuple[Variant, ...]:
    """Every learner trained with every setting's reward: key ``<setting>/<algo>``."""
    return tuple(
        Variant(
            key=f"{setting.key}/{algo}",
            label=label_of(algo),
            algo=algo,
            overrides=(
                f"scenario.num_uavs={config.num_uavs}",
                *config.train_overrides,
                *setting.overrides,
            ),
        )
        for setting in config.settings
        for algo in config.learners
    )


def _task_rows(
    setting: str,
    method: str,
    seed: int,
    evaluation: Evaluation,
    kinds: list[str],
    measures: dict[str, Array],
) -> list[Row]:
    return [
        {
            "setting": setting,
            "method": method,
            "seed": seed,
            "task": task,
            "reward": float(evaluation.reward[task]),
            "rate_bps": float(evaluation.rate_bps[task]),
            "energy_j": float(evaluation.total_energy_j[task]),
            "gain": float(evaluation.gain[task]),
            "violated_pairs": float(evaluation.violated_pairs[task]),
            "kind": kinds[task],
            **{name: float(values[task]) for name, values in measures.items()},
        }
        for task in range(len(kinds))
    ]


_MEANS = ("rate_bps", "energy_j", "gain", "violated_pairs", "flown_m", "approach")
_MEANS_MORE = ("spread_ratio", "gain_per_n")


def _summary(task_rows: list[Row]) -> list[Row]:
    groups: dict[tuple[str, str], list[Row]] = {}
    for row in task_rows:
        groups.setdefault((str(row["setting"]), str(row["method"])), []).append(row)
    rows: list[Row] = []
    for (setting, method), mine in groups.items():
        reward = summary_row([float(r["reward"]) for r in mine])
        counts = Counter(str(r["kind"]) for r in mine)
        rows.append(
            {
                "setting": setting,
                "method": method,
                **{f"reward_{k}": float(reward[k]) for k in ("mean", "ci_low", "ci_high")},
                **{
                    name: float(np.mean([float(r[name]) for r in mine]))
                    for name in (*_MEANS, *_MEANS_MORE)
                },
                "kind": max(KINDS, key=lambda kind: counts[kind]),
                **{f"{kind}_tasks": counts[kind] for kind in KINDS},
            }
        )
    return rows


def _setting_rows(rows: list[Row], config: RewardScaleConfig) -> list[Row]:
    answers: list[Row] = []
    for setting in config.settings:
        mine = {str(r["method"]): r for r in rows if r["setting"] == setting.key}
        flying = [m for m in (*map(label_of, config.learners), label_of(LAA)) if m in mine]
        thriftiest = min(flying, key=lambda m: float(mine[m]["energy_j"]))
        optimum = mine[GLOBAL]
        answers.append(
            {
                "setting": setting.key,
                **{name: getattr(setting.reward, name) for name, _ in _FACTORS},
                "optimum_kind": optimum["kind"],
                "optimum_gather_tasks": optimum["gather_tasks"],
                "optimum_reward": optimum["reward_mean"],
                "optimum_minus_stay": float(optimum["reward_mean"])
                - float(mine[label_of(START)]["reward_mean"]),
                "least_energy": thriftiest,
                "paper_picture": int(
                    optimum["kind"] == "gather" and thriftiest == label_of(_PAPER_LEARNER)
                ),
            }
        )
    return answers


def reward_scale_result(
    config: RewardScaleConfig, runs: TrainedRuns, context: StudyContext
) -> RewardScaleResult:
    """Score stay, LAA, the learners trained with each setting's reward and the global
    reference under every setting."""
    finished = runs.finished
    scenario = config.scenario
    tasks = study_task_set(scenario, config.tasks, config.task_seed)
    index = np.arange(config.tasks)
    fixed = {
        label_of(START): start_actions(tasks, scenario).numpy(),
        label_of(LAA): baseline_decisions(LAA, "formation", scenario, tasks, 1).actions,
    }
    task_rows: list[Row] = []
    for setting in config.settings:
        objective = BatchObjective(tasks, scenario, EnvConfig(reward=setting.reward))
        decided = {(label, 0): actions for label, actions in fixed.items()}
        for algo in config.learners:
            for seed, run_dir in enumerate(finished[f"{setting.key}/{algo}"]):
                decisions = run_decisions(label_of(algo), run_dir, scenario, tasks, 1)
                decided[label_of(algo), seed] = decisions.actions
        learned = {f"{m} s{s}": a.reshape(config.tasks, -1) for (m, s), a in decided.items()}
        best = global_search(objective, config.global_search, context.progress, initial=learned)
        decided[GLOBAL, 0] = np.stack([result.actions for result in best])
        for (method, seed), actions in decided.items():
            evaluation = objective(actions.reshape(config.tasks, -1), index)
            kinds, measures = formation_kinds(actions, tasks, evaluation.gain, scenario, config)
            task_rows += _task_rows(setting.key, method, seed, evaluation, kinds, measures)
    rows = _summary(task_rows)
    return RewardScaleResult(
        rows=rows,
        tasks=task_rows,
        settings=_setting_rows(rows, config),
        config=config,
    )


# ----------------------------------------------------------------------------- outputs
_PANELS = (
    ("reward_mean", "reward per agent"),
    ("energy_j", "flight energy of the swarm (J)"),
    ("rate_bps", "rate (bit/s)"),
    ("approach", "centroid approach to the BS's reference point (fraction)"),
)


def plot_reward_scale(
    rows: Rows, png_path: str | Path, *, title: str | None = None
) -> tuple[Path, Path]:
    """One panel per quantity against the setting, one marker line per method.

    Args:
        rows: columns ``setting``, ``method`` and those of ``_PANELS`` (``reward_mean``,
            ``energy_j`` [J], ``rate_bps`` [bit/s], ``approach`` [-]).
        png_path: where to save the PNG; the CSV goes beside it.
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    settings = methods_of(rows, "setting")
    methods = methods_of(rows)
    colors = colors_for(methods)
    figure = new_figure(4.2 * len(_PANELS) + 0.6, 4.2)
    for axes, (key, label) in zip(figure.subplots(1, len(_PANELS)), _PANELS, strict=True):
        gridded(axes)
        for method in methods:
            mine = {str(r["setting"]): float(r[key]) for r in rows if r["method"] == method}
            axes.plot(
                range(len(settings)),
                [mine.get(s, np.nan) for s in settings],
                color=colors[method],
                marker="o",
                markersize=4,
                linewidth=1.2,
                label=method,
            )
        axes.set_xticks(range(len(settings)), settings, rotation=45, ha="right", fontsize=7.5)
        axes.set_title(label, fontsize=9)
    figure.axes[0].legend(loc="best", fontsize=7.5)
    if title:
        figure.suptitle(title, fontsize=9.5)
    return save_figure(figure, rows, png_path)


def _budget_text(config: RewardScaleConfig) -> str:
    extra = f" + {' '.join(config.train_overrides)}" if config.train_overrides else ""
    return f"budget {config.budget}{extra}, {config.seeds} seed(s)"


_COLUMNS = (
    Column("setting", "setting"),
    Column("method", "method"),
    Column("kind", "kind"),
    Column("gather", "gather_tasks"),
    Column("reward", "reward_mean", 1.0, ".2f"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".3e"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("approach", "approach", 1.0, "+.2f"),
    Column("spread", "spread_ratio", 1.0, ".2f"),
    Column("G/N", "gain_per_n", 1.0, ".3f"),
)
_SETTING_COLUMNS = (
    Column("setting", "setting"),
    Column("optimum kind", "optimum_kind"),
    Column("gather tasks", "optimum_gather_tasks"),
    Column("optimum - stay", "optimum_minus_stay", 1.0, "+.2f"),
    Column("least energy", "least_energy"),
    Column("paper picture", "paper_picture"),
)


class RewardScale(Study[RewardScaleConfig, RewardScaleResult]):
    """The reward-scale study (module docstring)."""

    def grid(self, config: RewardScaleConfig) -> Grid:
        return Grid.of(training_variants(config), config)

    def compute(
        self, config: RewardScaleConfig, runs: TrainedRuns, context: StudyContext
    ) -> RewardScaleResult:
        return reward_scale_result(config, runs, context)

    def write(self, result: RewardScaleResult, out_dir: Path) -> list[Path]:
        out_dir = Path(out_dir)
        config = result.config
        paths = plot_reward_scale(
            result.rows,
            out_dir / "reward_scale.png",
            title=f"Reward-scale sensitivity: N = {config.num_uavs}, {config.tasks} tasks, "
            f"learners trained with each setting's reward ({_budget_text(config)})",
        )
        return [
            *paths,
            save_table_csv(result.tasks, out_dir / "reward_scale_tasks.csv"),
            save_table_csv(result.settings, out_dir / "reward_scale_settings.csv"),
        ]

    def table(self, result: RewardScaleResult) -> str:
        config = result.config
        return (
            f"Reward-scale sensitivity (N = {config.num_uavs}, {config.tasks} tasks, means over "
            f"tasks; learners trained with each setting's reward, {_budget_text(config)}; global "
            f"reference {config.global_search.budget} evaluations per task):\n"
            + format_table(result.rows, _COLUMNS)
            + "\nPer setting: the global optimum's kind, the least-energy method among the "
            "learners "
            "and LAA, and whether both match the paper (the swarm gathers, HATRPO-UCB the "
            "thriftiest):\n" + format_table(result.settings, _SETTING_COLUMNS)
        )


REWARD_SCALE = RewardScale(
    name="reward-scale",
    description="E_ref, U2B and U2U scale factors: the global optimum's kind (stay / gather / "
    "cluster), stay, LAA and learners trained with each reward",
    presets=REWARD_SCALE_PRESETS,
)
"""Beyond the paper: the reward's unstated scales."""
