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

:func:`reproduce_scaling` trains HATRPO-UCB and MAPPO for every N of a :class:`ScalingPreset`
(one sweep ``<runs_dir>/scaling-<preset>/``: resumable, on any backend), evaluates LAA directly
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
The peak resident memory (``summary.json``, :func:`uavcb.train.memory_usage`) is that of the
whole training process: it includes the interpreter, torch and its libraries (~300+ MiB before
any run) and is one run's own only when every run has its own process (the ``local`` backend on
Python >= 3.11, ``ray``, ``slurm``; not ``serial``).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats
from torch import nn

from uavcb.algos.base import Learner
from uavcb.env.core import UVAAEnv
from uavcb.evaluate import baseline_config, decision_latency_ms
from uavcb.experiments.aggregate import CONFIDENCE, Row, interval_row, load_metrics
from uavcb.experiments.reproduce import execution_from_args
from uavcb.experiments.sweep import (
    PRESETS,
    Execution,
    Preset,
    Sweep,
    Variant,
    grid_cells,
    run_sweep,
)
from uavcb.plots import palette_for, plot_versus_swarm_size, save_table_csv
from uavcb.policies.stacked import StackedLinear
from uavcb.train import TrainConfig, build_learner, evaluate_on_tasks, load_learner, make_env
from uavcb.validation import check_int, is_number

__all__ = [
    "BASELINE",
    "LEARNERS",
    "QUANTITIES",
    "SCALING_PRESETS",
    "PowerLawFit",
    "Quantity",
    "ScalingPreset",
    "ScalingReport",
    "fit_power_law",
    "measure_formation",
    "measure_run",
    "network_sizes",
    "reproduce_scaling",
    "run_from_args",
    "scaling_variants",
]

logger = logging.getLogger(__name__)

LEARNERS: tuple[tuple[str, str], ...] = (("hatrpo-ucb", "HATRPO-UCB"), ("mappo", "MAPPO"))
"""Trained methods: (registry name, label)."""
BASELINE: tuple[str, str] = ("laa", "LAA")
"""The geometric baseline evaluated at every N: (registry name, label)."""


# ----------------------------------------------------------------------------- the grid
@dataclass(frozen=True, kw_only=True)
class ScalingPreset:
    """Swarm sizes, training budget and latency timing of the scaling study."""

    name: str
    """Preset name (the sweep is ``scaling-<name>``)."""
    num_uavs: tuple[int, ...]
    """Swarm sizes N, increasing, each >= 2."""
    budget: Preset
    """Training budget of every run (overrides after which ``scenario.num_uavs`` is set) and
    the default number of seeds."""
    latency_repeats: int = 20
    """Timed deterministic forward passes per latency measurement (after one warm-up)."""
    latency_rounds: int = 5
    """Latency measurements per run; the median is reported (robust to other processes)."""
    description: str = ""
    """One line for the CLI help."""

    def __post_init__(self) -> None:
        sizes = self.num_uavs
        if not sizes or any(not isinstance(n, int) or isinstance(n, bool) or n < 2 for n in sizes):
            raise ValueError(f"num_uavs must be integers >= 2, got {sizes!r}")
        if list(sizes) != sorted(set(sizes)):
            raise ValueError(f"num_uavs must be strictly increasing, got {sizes!r}")
        check_int(self, "latency_repeats", "latency_rounds")


SCALING_PRESETS: dict[str, ScalingPreset] = {
    preset.name: preset
    for preset in (
        ScalingPreset(
            name="tiny",
            num_uavs=(2, 3),
            budget=Preset(
                name="tiny",
                overrides=(
                    "epochs=2",
                    "tasks_per_epoch=16",
                    "eval_tasks=16",
                    "eval_every=1",
                    "checkpoint_every=2",
                    "learner.hidden_sizes=[8,8]",
                ),
                seeds=1,
            ),
            latency_repeats=2,
            latency_rounds=1,
            description="smoke test: N in {2, 3}, 2 epochs x 16 tasks, 2 x 8 networks, 1 seed",
        ),
        ScalingPreset(
            name="quick",
            num_uavs=(4, 8, 16, 32, 64),
            budget=replace(PRESETS["quick"], seeds=2),
            latency_repeats=20,
            description="this machine: N in {4, ..., 64}, 200 epochs x 200 tasks, 2 seeds "
            "(~20 min on one core)",
        ),
        ScalingPreset(
            name="paper",
            num_uavs=(4, 8, 16, 32, 64),
            budget=replace(PRESETS["paper"], seeds=3),
            latency_repeats=50,
            description="the paper's budget: N in {4, ..., 64}, 2000 epochs x 200 tasks, 3 seeds",
        ),
    )
}
"""Presets of the scaling study."""


def scaling_variants(num_uavs: Sequence[int]) -> tuple[Variant, ...]:
    """One variant per learner and N: key ``<algo>/n<N>``, label the learner's."""
    return tuple(
        Variant(key=f"{algo}/n{n}", label=label, algo=algo, overrides=(f"scenario.num_uavs={n}",))
        for algo, label in LEARNERS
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
    """Term of the paper's complexity analysis that predicts it (:func:`_cost_models`):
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


def _layers(learner: Learner, name: str) -> list[StackedLinear]:
    module = getattr(learner, name, None)
    if not isinstance(module, nn.Module):
        raise ValueError(f"{type(learner).__name__} has no {name} network")
    return [layer for layer in module.modules() if isinstance(layer, StackedLinear)]


def network_sizes(learner: Learner) -> dict[str, int]:
    """Exact sizes of a learner's ``actor`` and ``critic`` (stacked or shared MLPs).

    Returns:
        ``actor_input`` / ``critic_input`` (input widths z_0), ``actor_macs`` / ``critic_macs``
        (``W = sum_i z_{i-1} z_i`` of one agent's network: MACs per sample, biases aside) and
        ``parameters`` (actor + critic, every agent's rows).
    """
    sizes: dict[str, int] = {}
    for name in ("actor", "critic"):
        layers = _layers(learner, name)
        sizes[f"{name}_input"] = int(layers[0].weight.shape[1])
        sizes[f"{name}_macs"] = sum(int(layer.weight[0].numel()) for layer in layers)
    sizes["parameters"] = sum(
        int(p.numel()) for name in ("actor", "critic") for p in getattr(learner, name).parameters()
    )
    return sizes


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


def _latency(learner: Learner, env: UVAAEnv, preset: ScalingPreset) -> dict[str, float]:
    """Median over ``preset.latency_rounds`` of :func:`decision_latency_ms` [ms]."""
    rounds = [
        decision_latency_ms(learner, env, preset.latency_repeats)
        for _ in range(preset.latency_rounds)
    ]
    return {key: float(np.median([r[key] for r in rounds])) for key in rounds[0]}


def measure_run(run_dir: Path, preset: ScalingPreset) -> Row:
    """Every :data:`QUANTITIES` entry of a finished training run, plus its sizes.

    Final metrics come from ``summary.json`` (the last evaluation), timers from
    ``metrics.csv``, memory from ``summary.json``; the decision latency is timed here on a
    batch of ``eval_tasks`` tasks (:func:`_latency`).
    """
    config, learner = load_learner(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    metrics = load_metrics(run_dir)
    memory = summary.get("memory", {})
    n = config.scenario.num_uavs
    env = make_env(config, config.eval_tasks, seed=config.eval_seed)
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
        **_latency(learner, env, preset),
        "run_dir": str(run_dir),
    }


def measure_formation(name: str, reference: TrainConfig, preset: ScalingPreset) -> Row:
    """Outcome and latency of a geometric baseline on ``reference``'s evaluation task set.

    The baseline flies the same ``eval_tasks`` tasks (seed ``eval_seed``, scenario, dtype) as the
    learners' final evaluation, so the numbers are comparable.
    """
    config = replace(
        baseline_config(name, reference.scenario),
        eval_tasks=reference.eval_tasks,
        eval_seed=reference.eval_seed,
        dtype=reference.dtype,
        device=reference.device,
    )
    env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    policy = build_learner(config, env)
    outcome = evaluate_on_tasks(policy, env, env.sample_tasks())
    n = config.scenario.num_uavs
    return {
        "algo": name,
        "num_uavs": n,
        "seed": 0,
        "obs_dim": env.observation_dim,
        "state_dim": env.state_dim,
        **_outcomes(outcome, n),
        **_latency(policy, env, preset),
    }


# ----------------------------------------------------------------------------- power laws
@dataclass(frozen=True)
class PowerLawFit:
    """Least-squares fit of ``log y = log a + k log N``."""

    slope: float
    """Exponent k."""
    intercept: float
    """``log a`` (natural log)."""
    ci_low: float
    """Lower end of the t-interval of k (NaN with fewer than 3 points)."""
    ci_high: float
    """Upper end of the t-interval of k."""
    r2: float
    """Coefficient of determination in log-log space."""
    points: int
    """Points fitted."""


def fit_power_law(
    num_uavs: Sequence[float], values: Sequence[float], confidence: float = CONFIDENCE
) -> PowerLawFit:
    """Fit ``y ~ a N^k`` by least squares on ``log y`` vs ``log N``.

    Args:
        num_uavs: ``[P]`` swarm sizes (repeated for several seeds).
        values: ``[P]`` measured values; non-finite or non-positive ones are dropped.
        confidence: coverage of the Student-t interval of k.

    Raises:
        ValueError: fewer than two distinct N with a usable value.
    """
    x, y = np.asarray(num_uavs, dtype=np.float64), np.asarray(values, dtype=np.float64)
    keep = np.isfinite(y) & (y > 0)
    x, y = np.log(x[keep]), np.log(y[keep])
    if np.unique(x).size < 2:
        raise ValueError(f"a power-law fit needs two distinct N, got {np.exp(np.unique(x))}")
    fit = stats.linregress(x, y)
    if x.size > 2:
        half = stats.t.ppf(0.5 + confidence / 2, x.size - 2) * fit.stderr
        low, high = fit.slope - half, fit.slope + half
    else:
        low = high = math.nan
    return PowerLawFit(
        float(fit.slope),
        float(fit.intercept),
        float(low),
        float(high),
        float(fit.rvalue**2),
        x.size,
    )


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
    return fit_power_law(grid, values).slope if values else math.nan


def _slope_rows(runs: Sequence[Row]) -> list[Row]:
    """Fitted exponents of every timed or sized quantity per method: over all N (range
    ``all``) and between neighbouring N (range ``<N1>-<N2>``), each from every run of those N
    (all seeds), beside the exponents of the paper's formulas (:func:`_cost_models`) over the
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
                        "slope": fit.slope,
                        "ci_low": fit.ci_low,
                        "ci_high": fit.ci_high,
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
    return is_number(value) and float(value) > 0  # type: ignore[arg-type]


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
                        interval_row(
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
class ScalingReport:
    """What :func:`reproduce_scaling` measured and wrote."""

    out_dir: Path
    """Where the files are."""
    runs: list[Row]
    """One row per run (and per N for LAA): ``runs.csv``."""
    slopes: list[Row]
    """Fitted exponents: ``slopes.csv``."""
    overview: list[Row]
    """Means per method and N: ``overview.csv``."""
    written: list[Path]
    """Files written."""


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


def _write(out_dir: Path, runs: list[Row], seeds: int, preset: ScalingPreset) -> ScalingReport:
    summaries = _summary_rows(runs)
    slopes = _slope_rows(runs)
    fits = [row for row in slopes if row["range"] == "all"]
    colors = palette_for([*(label for _, label in LEARNERS), BASELINE[1]])
    written: list[Path] = []
    for stem, panel_by_method, log_log, ylabel, title in _FIGURES:
        rows = _panelled(summaries, stem, panel_by_method)
        if not rows:
            continue
        written.extend(
            plot_versus_swarm_size(
                rows,
                out_dir / f"{stem}.png",
                fits=_panelled(fits, stem, panel_by_method) if log_log else (),
                log_y=log_log,
                ylabel=ylabel,
                title=f"{title}\npreset {preset.name}, seeds: {seeds}; mean over seeds, 95 % "
                "bootstrap CI" + ("; dashed: fitted $N^k$" if log_log else ""),
                colors=None if panel_by_method else colors,
            )
        )
    overview = _overview_rows(summaries)
    for name, table in (
        ("slopes", slopes),
        ("sizes", _size_rows(runs)),
        ("overview", overview),
        ("runs", runs),
    ):
        written.append(save_table_csv(table, out_dir / f"{name}.csv"))
    return ScalingReport(out_dir, runs, slopes, overview, written)


def reproduce_scaling(
    preset: str,
    seeds: int | None,
    out: Path,
    runs_dir: Path,
    execution: Execution | None = None,
    *,
    progress: bool = True,
) -> ScalingReport:
    """Train (or resume, or skip) every run of the scaling grid, measure them and LAA, write.

    Args:
        preset: a name of :data:`SCALING_PRESETS`.
        seeds: seeds 0 .. seeds - 1; ``None`` = the preset's number.
        out: output folder.
        runs_dir: root of run directories; the runs go to ``runs_dir / "scaling-<preset>"``.
        execution: sweep backend and workers (default: local processes, one per CPU).
        progress: show a progress bar over runs.

    Raises:
        ValueError: an unknown preset, or ``seeds < 1``.
        SweepFailed: some runs failed (after the outputs of the others were written).
    """
    if preset not in SCALING_PRESETS:
        raise ValueError(f"preset must be one of {', '.join(SCALING_PRESETS)}, got {preset!r}")
    chosen = SCALING_PRESETS[preset]
    count = chosen.budget.seeds if seeds is None else seeds
    grid = grid_cells(scaling_variants(chosen.num_uavs), chosen.budget, count)
    cells = tuple(cell for variant_cells in grid.values() for cell in variant_cells)
    report = run_sweep(
        Sweep(f"scaling-{chosen.name}", cells), runs_dir, execution, progress=progress
    )
    labels = dict(LEARNERS)
    finished = report.finished_runs(grid)
    runs: list[Row] = [
        {"method": labels[variant.algo], "key": variant.key, **measure_run(run_dir, chosen)}
        for variant in scaling_variants(chosen.num_uavs)
        for run_dir in finished[variant.key]
    ]
    name, label = BASELINE
    for n in chosen.num_uavs:
        reference = grid[f"{LEARNERS[0][0]}/n{n}"][0].config(report.sweep_dir)
        measured = measure_formation(name, reference, chosen)
        runs.append({"method": label, "key": f"{name}/n{n}", **measured})
    result = _write(Path(out), runs, count, chosen)
    for path in result.written:
        logger.info("wrote %s", path)
    report.raise_for_failures()
    return result


def run_from_args(args: argparse.Namespace) -> ScalingReport:
    """:func:`reproduce_scaling` with the options of
    :func:`uavcb.experiments.reproduce.add_arguments` (``--preset`` of :data:`SCALING_PRESETS`).
    """
    return reproduce_scaling(
        args.preset,
        args.seeds,
        args.out,
        args.runs_dir,
        execution_from_args(args),
        progress=not args.no_progress,
    )
