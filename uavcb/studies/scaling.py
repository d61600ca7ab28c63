"""Scaling with the swarm size N: what HATRPO-UCB, MAPPO and LAA reach, and what the learners cost.

The paper's complexity analysis (Sec. 4.2.4, "Complexity of training" / "Complexity of
inference") counts, per agent, ``W = sum_i z_{i-1} z_i`` multiply-accumulates (MACs) per sample
of a network of widths ``z_0 .. z_{L+1}``:

* training, per update: actor ``O(N (l_bt n_epi W + l_conj W^2))`` (trust-region step, line
  search), critic ``O(N n_epi W)`` (stochastic gradients);
* inference, per task: ``O(N W)``.

With the widths held fixed both are linear in N. But the input width ``z_0`` grows with N: the
enhanced observation has ``5 + 2 (N - 1) + 3`` entries (paper Eq. 11), the agent-specific state
``4 N + 3 + 4 + (N - 1)``, the EP state ``4 N + 3``, and MAPPO's shared networks read an N-long
one-hot agent id as well. Once ``2 N`` is comparable with the hidden width (64), ``W`` grows
linearly, ``N W`` like ``N^2`` and the paper's ``N W^2`` term like ``N^3``. Our trust-region
step never forms ``H``: each conjugate-gradient iteration is one Fisher-vector product, a
pass of ``O(n_epi W)``, so the actor update costs ``O(N n_epi W (l_conj + l_bt))``. The env's
pairwise terms (gain ``I^T S I``, U2U distances) are ``O(N^2)`` per task.

:class:`Scaling` trains HATRPO-UCB and MAPPO for every N of a :class:`ScalingConfig`
(one sweep ``<runs_dir>/scaling-<budget>/``: resumable, on any backend), evaluates LAA directly
on the learners' evaluation task set, and writes to ``out``:

=====================  ======================================================================
``metrics_vs_n``       final evaluation reward, rate, energy, gain (also per UAV) vs N: mean
                       over seeds, 95 % bootstrap interval
``timers_vs_n``        time per epoch of each timer of the training loop vs N (log-log), with
                       the fitted power laws
``memory_vs_n``        peak resident memory of the training process, what the run added to it,
                       parameter count and one epoch's rollout tensors (the last two exact)
``latency_vs_n``       deterministic decision latency, one task alone and per task in a batch
``slopes.csv``         fitted exponents k of ``y ~ N^k`` (all N, and between neighbouring N)
                       beside the exponents of the paper's formulas over the same N
``sizes.csv``          observation / state / network input widths, MACs, parameters per N
``overview.csv``       one line per method and N: the headline means
``runs.csv``           every measurement of every run (and of LAA), with its run directory
=====================  ======================================================================

Each figure is a PNG with its CSV of the same stem. A timer is the median over the epochs after
the first (the first pays one-off set-up costs; the median resists other processes' bursts).
The peak resident memory (``summary.json``, :func:`uavcb.runs.memory_usage`) is that of the
whole training process: it includes the interpreter, torch and its libraries (~300+ MiB before
any run) and is one run's own only when every run has its own process (the ``local`` backend on
Python >= 3.11, ``ray``, ``slurm``; not ``serial``).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.ticker import (
    FuncFormatter,
    NullFormatter,
)

from uavcb.algos.base import network_sizes
from uavcb.env.core import UVAAEnv
from uavcb.evaluate import decision_latency_ms
from uavcb.experiments.grid import Grid, GridConfig, Variant
from uavcb.experiments.stats import fit_power_law, load_metrics, summary_row
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.plotting import (
    Rows,
    colors_for,
    column,
    finish_figure,
    grid_shape,
    gridded,
    log_ticks,
    methods_of,
    new_figure,
    palette_for,
    save_table_csv,
)
from uavcb.registry import label_of
from uavcb.runs import (
    DeterministicPolicy,
    TrainConfig,
    baseline_like,
    evaluate_on_tasks,
    load_policy,
)
from uavcb.tables import Column, Row, format_table
from uavcb.validation import check_int, is_number

__all__ = [
    "BASELINE",
    "LEARNER_ALGOS",
    "QUANTITIES",
    "SCALING_PRESETS",
    "Quantity",
    "SCALING",
    "ScalingConfig",
    "ScalingResult",
    "measure_formation",
    "measure_run",
    "scaling_result",
    "scaling_variants",
]

logger = logging.getLogger(__name__)

LEARNER_ALGOS: tuple[str, ...] = ("hatrpo-ucb", "mappo")
"""Trained methods: (registry name, label)."""
BASELINE = "laa"
"""The geometric baseline evaluated at every N: (registry name, label)."""


# ----------------------------------------------------------------------------- the grid
@dataclass(frozen=True, kw_only=True)
class ScalingConfig(GridConfig):
    """Swarm sizes, training budget and latency timing of the scaling study."""

    num_uavs: tuple[int, ...] = (4, 8, 16, 32, 64)
    """Swarm sizes N, increasing, each >= 2."""
    budget: str = "quick"
    """Training budget of every run: a key of :data:`uavcb.experiments.grid.BUDGETS`
    (``scenario.num_uavs`` is set after its overrides)."""
    seeds: int = 2
    """Seeds 0 .. seeds - 1 of every learner and N."""
    latency_repeats: int = 20
    """Timed deterministic forward passes per latency measurement (after one warm-up)."""
    latency_rounds: int = 5
    """Latency measurements per run; the median is reported (robust to other processes)."""

    def __post_init__(self) -> None:
        sizes = self.num_uavs
        if not sizes or any(not isinstance(n, int) or isinstance(n, bool) or n < 2 for n in sizes):
            raise ValueError(f"num_uavs must be integers >= 2, got {sizes!r}")
        if list(sizes) != sorted(set(sizes)):
            raise ValueError(f"num_uavs must be strictly increasing, got {sizes!r}")
        super().__post_init__()
        check_int(self, "latency_repeats", "latency_rounds")

    @property
    def sweep_name(self) -> str:
        """The runs folder of the scaling grid: ``scaling-<budget>`` (its runs vary N)."""
        return f"scaling-{self.budget}"


SCALING_PRESETS: dict[str, ScalingConfig] = {
    "tiny": ScalingConfig(
        num_uavs=(2, 3), budget="tiny", seeds=1, latency_repeats=2, latency_rounds=1
    ),
    "quick": ScalingConfig(),
    "paper": ScalingConfig(budget="paper", seeds=3, latency_repeats=50),
}
"""Presets: ``tiny`` (N in {2, 3}, the tiny budget, 1 seed), ``quick`` (N in {4, ..., 64}, 200
epochs x 200 tasks, 2 seeds, ~20 min on one core), ``paper`` (2000 epochs, 3 seeds)."""


def scaling_variants(num_uavs: Sequence[int]) -> tuple[Variant, ...]:
    """One variant per learner and N: key ``<algo>/n<N>``, label the learner's."""
    return tuple(
        Variant(
            key=f"{algo}/n{n}",
            label=label_of(algo),
            algo=algo,
            overrides=(f"scenario.num_uavs={n}",),
        )
        for algo in LEARNER_ALGOS
        for n in num_uavs
    )


# ----------------------------------------------------------------------------- what is measured
@dataclass(frozen=True)
class Quantity:
    """A measured quantity of a run."""

    key: str
    """Column of ``runs.csv``."""
    label: str
    """Panel or legend label, with its unit."""
    figure: str
    """Stem of the figure that draws it: ``metrics_vs_n``, ``timers_vs_n``, ``memory_vs_n`` or
    ``latency_vs_n``."""
    cost: str = ""
    """Term of the paper's complexity analysis that predicts it (``_cost_models``):
    ``inference``, ``actor``, ``critic``, ``update``, ``epoch``; empty = no prediction."""


QUANTITIES: tuple[Quantity, ...] = (
    Quantity("reward", "Reward per agent", "metrics_vs_n"),
    Quantity("rate_bps", "Rate (bit/s)", "metrics_vs_n"),
    Quantity("energy_j", "Flight energy, all UAVs (J)", "metrics_vs_n"),
    Quantity("gain", "Array gain", "metrics_vs_n"),
    Quantity("energy_j_per_uav", "Flight energy per UAV (J)", "metrics_vs_n"),
    Quantity("gain_per_uav", "Array gain / N", "metrics_vs_n"),
    Quantity("rollout_s", "rollout", "timers_vs_n", "inference"),
    Quantity("actor_update_s", "actor update", "timers_vs_n", "actor"),
    Quantity("critic_update_s", "critic update", "timers_vs_n", "critic"),
    Quantity("update_s", "update (actor + critic)", "timers_vs_n", "update"),
    Quantity("epoch_s", "rollout + update", "timers_vs_n", "epoch"),
    Quantity("wall_per_epoch_s", "wall time per epoch (with eval, logs)", "timers_vs_n", "epoch"),
    Quantity("peak_rss_mib", "Peak resident memory (MiB)", "memory_vs_n"),
    Quantity("run_rss_mib", "Resident memory added by the run (MiB)", "memory_vs_n"),
    Quantity("parameters", "Parameters, actor + critic", "memory_vs_n"),
    Quantity("rollout_mib", "One epoch's rollout tensors (MiB)", "memory_vs_n"),
    Quantity("cuda_max_allocated_mib", "CUDA peak allocated (MiB)", "memory_vs_n"),
    Quantity("latency_ms_single_task", "Latency, one task (ms)", "latency_vs_n", "inference"),
    Quantity(
        "latency_ms_per_task_batched", "Latency per task, batched (ms)", "latency_vs_n", "inference"
    ),
)
"""Everything reported per run, in figure order."""

_TIMERS = {
    "rollout_s": "timers/rollout_s",
    "actor_update_s": "timers/actor_update_s",
    "critic_update_s": "timers/critic_update_s",
    "update_s": "timers/update_s",
}
"""Timer columns of ``runs.csv`` -> columns of ``metrics.csv``."""


def _steady_median(values: np.ndarray) -> float:
    """Median over the epochs after the first (all of them when there is one)."""
    return float(np.median(values[1:] if values.size > 1 else values))


def _outcomes(final_eval: Mapping[str, float], num_uavs: int) -> Row:
    energy, gain = final_eval["eval/energy_j"], final_eval["eval/gain"]
    return {
        "reward": final_eval["eval/reward"],
        "rate_bps": final_eval["eval/rate_bps"],
        "energy_j": energy,
        "gain": gain,
        "energy_j_per_uav": energy / num_uavs,
        "gain_per_uav": gain / num_uavs,
    }


def _latency(policy: DeterministicPolicy, env: UVAAEnv, config: ScalingConfig) -> dict[str, float]:
    """Median over ``config.latency_rounds`` of :func:`decision_latency_ms` [ms]."""
    rounds = [
        decision_latency_ms(policy, env, config.latency_repeats)
        for _ in range(config.latency_rounds)
    ]
    return {key: float(np.median([r[key] for r in rounds])) for key in rounds[0]}


def measure_run(run_dir: Path, scaling: ScalingConfig) -> Row:
    """Every :data:`QUANTITIES` entry of a finished training run, plus its sizes.

    Final metrics come from ``summary.json`` (the last evaluation), timers from
    ``metrics.csv``, memory from ``summary.json``; the decision latency is timed here on a
    batch of ``eval_tasks`` tasks (``_latency``).
    """
    policy = load_policy(run_dir)
    config, learner = policy.config, policy.learner
    summary = json.loads((run_dir / "summary.json").read_text())
    metrics = load_metrics(run_dir)
    memory = summary.get("memory", {})
    n = config.scenario.num_uavs
    env = policy.make_env(config.eval_tasks, seed=config.eval_seed)
    return {
        "algo": config.algo,
        "num_uavs": n,
        "seed": config.seed,
        "obs_dim": env.observation_dim,
        "state_dim": env.state_dim,
        **network_sizes(learner),
        "tasks_per_epoch": config.tasks_per_epoch,
        "cg_iterations": getattr(config.learner, "cg_iterations", 0),
        "line_search_steps": getattr(config.learner, "line_search_steps", 0),
        **_outcomes(summary["final_eval"], n),
        **{key: _steady_median(metrics[column]) for key, column in _TIMERS.items()},
        "epoch_s": _steady_median(metrics["timers/rollout_s"] + metrics["timers/update_s"]),
        "wall_per_epoch_s": float(summary["wall_time_s"]) / config.epochs,
        "peak_rss_mib": memory.get("peak_rss_mib", math.nan),
        "start_rss_mib": memory.get("start_rss_mib", math.nan),
        "run_rss_mib": memory.get("peak_rss_mib", math.nan) - memory.get("start_rss_mib", math.nan),
        "rollout_mib": memory.get("rollout_bytes", math.nan) / 2**20,
        "cuda_max_allocated_mib": memory.get("cuda_max_allocated_mib", math.nan),
        **_latency(policy, env, scaling),
        "run_dir": str(run_dir),
    }


def measure_formation(name: str, reference: TrainConfig, scaling: ScalingConfig) -> Row:
    """Outcome and latency of a geometric baseline on ``reference``'s evaluation task set.

    The baseline flies the same ``eval_tasks`` tasks (seed ``eval_seed``, scenario, dtype) as the
    learners' final evaluation, so the numbers are comparable.
    """
    policy = baseline_like(name, reference)
    config = policy.config
    env = policy.make_env(config.eval_tasks, seed=config.eval_seed, deployed=False)
    outcome = evaluate_on_tasks(policy.learner, env, env.sample_tasks())
    n = config.scenario.num_uavs
    return {
        "algo": name,
        "num_uavs": n,
        "seed": 0,
        "obs_dim": env.observation_dim,
        "state_dim": env.state_dim,
        **_outcomes(outcome, n),
        **_latency(policy, env, scaling),
    }


def _cost_models(sizes: Mapping[str, float | int | str]) -> dict[str, tuple[float, float]]:
    """Per cost term, ``(paper's count, MAC count)`` of one method at one N (Sec. 4.2.4).

    Paper: inference ``N W_a``; actor ``N (l_bt n W_a + l_conj W_a^2)`` for a trust-region
    learner, ``N n W_a`` (stochastic gradients, as the paper's critic) otherwise; critic
    ``N n W_c``; update = actor + critic; epoch = update + ``n`` inferences. MACs: the networks'
    multiply-accumulates per task that the passes of the term run: ``N W_a``, ``N W_c`` or
    ``N (W_a + W_c)`` (constant pass counts do not change the exponent).
    """
    n, batch = float(sizes["num_uavs"]), float(sizes["tasks_per_epoch"])
    actor, critic = float(sizes["actor_macs"]), float(sizes["critic_macs"])
    conj, search = float(sizes["cg_iterations"]), float(sizes["line_search_steps"])
    inference = n * actor
    actor_paper = n * (search * batch * actor + conj * actor**2) if conj else n * batch * actor
    critic_paper = n * batch * critic
    both = n * (actor + critic)
    return {
        "inference": (inference, inference),
        "actor": (actor_paper, inference),
        "critic": (critic_paper, n * critic),
        "update": (actor_paper + critic_paper, both),
        "epoch": (actor_paper + critic_paper + batch * inference, both),
    }


def _model_slope(grid: Sequence[int], values: Sequence[float]) -> float:
    return fit_power_law(grid, values).slope.estimate if values else math.nan


def _slope_rows(runs: Sequence[Row]) -> list[Row]:
    """Fitted exponents of every timed or sized quantity per method: over all N (range
    ``all``) and between neighbouring N (range ``<N1>-<N2>``), each from every run of those N
    (all seeds), beside the exponents of the paper's formulas (``_cost_models``) over the
    same N."""
    rows: list[Row] = []
    for quantity in QUANTITIES:
        if quantity.figure == "metrics_vs_n":
            continue
        for method in _ordered(row["method"] for row in runs):
            mine = [r for r in runs if r["method"] == method and _positive(r.get(quantity.key))]
            by_n = {int(r["num_uavs"]): r for r in mine}  # sizes do not depend on the seed
            grid = sorted(by_n)
            if len(grid) < 2:
                continue
            predicted = bool(quantity.cost) and "actor_macs" in mine[0]
            models = {n: _cost_models(by_n[n])[quantity.cost] for n in grid} if predicted else {}
            spans = [
                ("all", grid),
                *((f"{a}-{b}", [a, b]) for a, b in zip(grid, grid[1:], strict=False)),
            ]
            for name, window in spans:
                points = [r for r in mine if int(r["num_uavs"]) in window]
                fit = fit_power_law(
                    [float(r["num_uavs"]) for r in points], [float(r[quantity.key]) for r in points]
                )
                rows.append(
                    {
                        "quantity": quantity.key,
                        "label": quantity.label,
                        "method": method,
                        "range": name,
                        "n_min": window[0],
                        "n_max": window[-1],
                        "points": fit.points,
                        "slope": fit.slope.estimate,
                        "ci_low": fit.slope.low,
                        "ci_high": fit.slope.high,
                        "r2": fit.r2,
                        "intercept": fit.intercept,
                        "exponent_paper_fixed_widths": 1.0 if predicted else math.nan,
                        "exponent_paper_formula": _model_slope(
                            window, [models[n][0] for n in window] if predicted else []
                        ),
                        "exponent_macs": _model_slope(
                            window, [models[n][1] for n in window] if predicted else []
                        ),
                    }
                )
    return rows


# ----------------------------------------------------------------------------- tables
def _positive(value: object) -> bool:
    return isinstance(value, int | float) and is_number(value) and value > 0


def _ordered(values: Iterable[object]) -> list[str]:
    return list(dict.fromkeys(str(value) for value in values))


def _summary_rows(runs: Sequence[Row]) -> list[Row]:
    """Mean over seeds and 95 % bootstrap interval of every quantity per method and N."""
    rows: list[Row] = []
    for quantity in QUANTITIES:
        for method in _ordered(row["method"] for row in runs):
            for n in sorted({int(row["num_uavs"]) for row in runs if row["method"] == method}):
                values = [
                    float(row[quantity.key])
                    for row in runs
                    if row["method"] == method
                    and row["num_uavs"] == n
                    and is_number(row.get(quantity.key))
                ]
                if values:
                    rows.append(
                        summary_row(
                            values,
                            quantity=quantity.key,
                            label=quantity.label,
                            method=method,
                            num_uavs=n,
                        )
                    )
    return rows


def _panelled(rows: Iterable[Row], figure: str, panel_by_method: bool) -> list[Row]:
    """The rows of ``figure``'s quantities with ``panel`` and ``series`` set: one panel per
    method and a line per quantity, or one panel per quantity and a line per method."""
    keys = {quantity.key for quantity in QUANTITIES if quantity.figure == figure}
    return [
        {
            "panel": row["method"] if panel_by_method else row["label"],
            "series": row["label"] if panel_by_method else row["method"],
            **row,
        }
        for row in rows
        if row["quantity"] in keys
    ]


_OVERVIEW = (
    "reward",
    "rate_bps",
    "energy_j_per_uav",
    "gain",
    "epoch_s",
    "peak_rss_mib",
    "parameters",
    "latency_ms_per_task_batched",
)
"""Quantities of ``overview.csv`` (means over seeds)."""


def _overview_rows(summaries: Sequence[Row]) -> list[Row]:
    keyed = {(row["method"], row["num_uavs"], row["quantity"]): row["mean"] for row in summaries}
    pairs = dict.fromkeys((row["method"], row["num_uavs"]) for row in summaries)
    return [
        {
            "method": method,
            "num_uavs": n,
            **{key: keyed.get((method, n, key), math.nan) for key in _OVERVIEW},
        }
        for method, n in pairs
    ]


_SIZE_COLUMNS = (
    "method",
    "num_uavs",
    "obs_dim",
    "state_dim",
    "actor_input",
    "critic_input",
    "actor_macs",
    "critic_macs",
    "parameters",
    "rollout_mib",
)


def _size_rows(runs: Sequence[Row]) -> list[Row]:
    """One row per method and N (sizes do not depend on the seed)."""
    seen: dict[tuple[object, object], Row] = {}
    for row in runs:
        seen.setdefault(
            (row["method"], row["num_uavs"]),
            {key: row[key] for key in _SIZE_COLUMNS if key in row},
        )
    return list(seen.values())


# ----------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class ScalingResult:
    """What the scaling study measured."""

    config: ScalingConfig
    """The study's config."""
    runs: list[Row]
    """One row per run (and per N for LAA): ``runs.csv``."""
    summaries: list[Row]
    """Means and intervals per method, N and quantity."""
    slopes: list[Row]
    """Fitted exponents: ``slopes.csv``."""
    overview: list[Row]
    """Means per method and N: ``overview.csv``."""


_FIGURES = (
    ("metrics_vs_n", False, False, None, "Final evaluation on the training task distribution"),
    (
        "timers_vs_n",
        True,
        True,
        "Time per epoch (s)",
        "Training time per epoch (median over epochs)",
    ),
    ("memory_vs_n", False, True, None, "Memory of training"),
    ("latency_vs_n", False, True, None, "Deterministic decision latency"),
)
"""(stem, one panel per method (else per quantity), log-log with fits, y label, title)."""


def scaling_result(config: ScalingConfig, runs: TrainedRuns) -> ScalingResult:
    """Measure every finished run of the scaling grid, and LAA at every N."""
    finished = runs.finished
    measured_runs: list[Row] = [
        {"method": variant.label, "key": variant.key, **measure_run(run_dir, config)}
        for variant in scaling_variants(config.num_uavs)
        for run_dir in finished[variant.key]
    ]
    for n in config.num_uavs:
        run_config = runs.cell_config(f"{LEARNER_ALGOS[0]}/n{n}")
        measured = measure_formation(BASELINE, run_config, config)
        measured_runs.append({"method": label_of(BASELINE), "key": f"{BASELINE}/n{n}", **measured})
    summaries = _summary_rows(measured_runs)
    return ScalingResult(
        config, measured_runs, summaries, _slope_rows(measured_runs), _overview_rows(summaries)
    )


_OVERVIEW_COLUMNS = (
    Column("method", "method"),
    Column("N", "num_uavs"),
    Column("reward", "reward", 1.0, ".2f"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".3e"),
    Column("energy/UAV (J)", "energy_j_per_uav", 1.0, ".0f"),
    Column("gain", "gain", 1.0, ".2f"),
    Column("epoch (ms)", "epoch_s", 1e3, ".1f"),
    Column("peak RSS (MiB)", "peak_rss_mib", 1.0, ".0f"),
    Column("parameters", "parameters", 1.0, ".0f"),
    Column("latency/task (us)", "latency_ms_per_task_batched", 1e3, ".2f"),
)

_SLOPE_COLUMNS = (
    Column("quantity", "label"),
    Column("method", "method"),
    Column("k (y ~ N^k)", "slope", 1.0, ".2f"),
    Column("95 % CI", "ci_low", 1.0, ".2f"),
    Column("", "ci_high", 1.0, ".2f"),
    Column("paper, fixed widths", "exponent_paper_fixed_widths", 1.0, ".0f"),
    Column("paper formula", "exponent_paper_formula", 1.0, ".2f"),
    Column("network MACs", "exponent_macs", 1.0, ".2f"),
)


class Scaling(Study[ScalingConfig, ScalingResult]):
    """The scaling study (module docstring)."""

    def grid(self, config: ScalingConfig) -> Grid:
        # timers and memory are a run's own only when it trains alone
        return Grid.of(scaling_variants(config.num_uavs), config, alone=True)

    def compute(
        self, config: ScalingConfig, runs: TrainedRuns, context: StudyContext
    ) -> ScalingResult:
        return scaling_result(config, runs)

    def write(self, result: ScalingResult, out_dir: Path) -> list[Path]:
        config = result.config
        fits = [row for row in result.slopes if row["range"] == "all"]
        colors = palette_for([*map(label_of, LEARNER_ALGOS), label_of(BASELINE)])
        written: list[Path] = []
        for stem, panel_by_method, log_log, ylabel, title in _FIGURES:
            rows = _panelled(result.summaries, stem, panel_by_method)
            if not rows:
                continue
            written.extend(
                plot_versus_swarm_size(
                    rows,
                    out_dir / f"{stem}.png",
                    fits=_panelled(fits, stem, panel_by_method) if log_log else (),
                    log_y=log_log,
                    ylabel=ylabel,
                    title=f"{title}\nbudget {config.budget}, seeds: {config.seeds}; mean over "
                    "seeds, "
                    "95 % bootstrap CI" + ("; dashed: fitted $N^k$" if log_log else ""),
                    colors=None if panel_by_method else colors,
                )
            )
        for name, table in (
            ("slopes", result.slopes),
            ("sizes", _size_rows(result.runs)),
            ("overview", result.overview),
            ("runs", result.runs),
        ):
            written.append(save_table_csv(table, out_dir / f"{name}.csv"))
        return written

    def table(self, result: ScalingResult) -> str:
        return (
            f"Scaling with the swarm size N (budget {result.config.budget}), means over seeds:\n"
            + format_table(result.overview, _OVERVIEW_COLUMNS)
            + "\nFitted exponents k over all N, beside the paper's complexity (Sec. 4.2.4) with "
            "fixed widths, its formula with the real input widths z_0(N), and the networks' MACs:\n"
            + format_table([r for r in result.slopes if r["range"] == "all"], _SLOPE_COLUMNS)
        )


SCALING = Scaling(
    name="scaling",
    description="reward, rate, energy, time per epoch, memory and latency vs swarm size N "
    "(paper Sec. 4.2.4)",
    presets=SCALING_PRESETS,
)
"""Cost and outcome versus the swarm size."""


# ----------------------------------------------------------------------------- figures


def plot_versus_swarm_size(
    rows: Rows,
    png_path: str | Path,
    *,
    fits: Rows = (),
    log_y: bool = True,
    ylabel: str | None = None,
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
    max_columns: int = 3,
) -> tuple[Path, Path]:
    """Quantities versus swarm size N (log x), one panel per ``panel``, one line per ``series``:
    the estimate with its confidence interval as error bars; fitted power laws dashed.

    Args:
        rows: columns ``panel`` (panel title: the quantity with its unit, or a method),
            ``series`` (legend label), ``num_uavs``, ``mean``, ``ci_low``, ``ci_high``.
        png_path: where to save the PNG; the CSV goes beside it.
        fits: columns ``panel``, ``series``, ``slope`` (exponent k), ``intercept`` (natural
            log of the prefactor a), ``n_min``, ``n_max``: ``a N^k`` is drawn dashed over
            [n_min, n_max] and k labels the series.
        log_y: logarithmic y axes (a panel with a bound <= 0 stays linear).
        ylabel: y-axis label of every panel (when the panel titles do not give the unit).
        title: figure title.
        colors: series -> colour; others take :data:`~uavcb.plotting.style.PALETTE` in order.
        max_columns: panels per row.

    Returns:
        ``(png_path, csv_path)``.
    """
    panels = methods_of(rows, "panel")
    series = methods_of(rows, "series")
    palette = colors_for(series, colors)
    fitted = {(str(fit["panel"]), str(fit["series"])): fit for fit in fits}
    nrows, ncols = grid_shape(max(len(panels), 1), max_columns)
    figure = new_figure(4.3 * ncols, 3.5 * nrows + 0.5)
    grid = figure.subplots(nrows, ncols, squeeze=False).ravel()
    sizes = sorted({int(row["num_uavs"]) for row in rows})
    for axes, panel in zip(grid, panels, strict=False):
        gridded(axes)
        own = [row for row in rows if row["panel"] == panel]
        for index, name in enumerate(series):
            mine = [row for row in own if row["series"] == name]
            if not mine:
                continue
            n = column(mine, "num_uavs")
            mean, low, high = (column(mine, key) for key in ("mean", "ci_low", "ci_high"))
            label = name
            fit = fitted.get((panel, name))
            if fit is not None:
                slope, intercept = float(fit["slope"]), float(fit["intercept"])
                span = [float(fit["n_min"]), float(fit["n_max"])]
                axes.plot(
                    span,
                    [math.exp(intercept) * x**slope for x in span],
                    color=palette[name],
                    linestyle="--",
                    linewidth=1.0,
                )
                label = f"{name}: $N^{{{slope:.2f}}}$"
            axes.errorbar(
                n,
                mean,
                yerr=[
                    [m - lo for m, lo in zip(mean, low, strict=True)],
                    [hi - m for m, hi in zip(mean, high, strict=True)],
                ],
                color=palette[name],
                marker="os^Dv"[index % 5],
                markersize=4,
                linewidth=1.4,
                capsize=2.5,
                label=label,
            )
        axes.set_xscale("log")
        log_ticks(axes.xaxis, sizes)
        if log_y and own and all(float(row["ci_low"]) > 0 for row in own):
            axes.set_yscale("log")
            plain = FuncFormatter(lambda value, _: f"{value:g}")
            decades = math.log10(max(column(own, "ci_high")) / min(column(own, "ci_low")))
            axes.yaxis.set_major_formatter(plain)
            axes.yaxis.set_minor_formatter(plain if decades < 1 else NullFormatter())
            axes.tick_params(axis="y", which="minor", labelsize=7)
        axes.set_xlabel("Swarm size N (UAVs)")
        axes.set_title(str(panel), fontsize=9.5)
        if ylabel:
            axes.set_ylabel(ylabel)
        if fitted:  # the exponents differ by panel: a legend under each
            axes.legend(
                fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=2, frameon=False
            )
    for axes in grid[len(panels) :]:
        axes.set_visible(False)
    entries: dict[str, Artist] = {}
    if series and not fitted:
        for axes in grid:
            for handle, label in zip(*axes.get_legend_handles_labels(), strict=True):
                entries.setdefault(label, handle)
    return finish_figure(figure, rows, png_path, entries, 4.3 * ncols, title)
