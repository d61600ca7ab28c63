"""Multi-seed statistics of runs: curves with confidence bands, final values, intervals.

Following rliable (Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS
2021): a point estimate over seeds (the mean, or the interquartile mean IQM = the mean of the
middle 50 % of the seeds) with a 95 % percentile-bootstrap confidence interval obtained by
resampling the seeds with replacement (a numpy Generator with a fixed seed, 2000 resamples), so
that the same runs always give the same bands.

Every function returns tidy rows (``dict`` of column -> value) that go unchanged into a plot and
into the CSV beside it. The declarative figure spec :class:`CurveFigure` (metric, variants,
smoothing, axis labels) lives here so that the experiment modules can declare their figures as
data.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from omegaconf import OmegaConf
from scipy.stats import trim_mean

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "CurveFigure",
    "Row",
    "Statistic",
    "aligned_curves",
    "bootstrap_interval",
    "curve_rows",
    "final_rows",
    "final_values",
    "interval_row",
    "iqm",
    "load_metrics",
    "num_uavs",
    "seed_task_interval",
    "smooth",
]

Row = dict[str, float | int | str]
"""One tidy row: column -> value."""
Statistic = Literal["mean", "iqm"]
"""Point estimate over seeds."""

BOOTSTRAP_RESAMPLES = 2000
"""Bootstrap resamples of the seeds."""
BOOTSTRAP_SEED = 20240607
"""Seed of the bootstrap's numpy Generator."""
CONFIDENCE = 0.95
"""Coverage of the confidence intervals."""

Array = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class CurveFigure:
    """A learning-curve figure: one metric of ``metrics.csv`` versus epoch, one curve per
    variant, mean over seeds with a 95 % bootstrap band; plus the final value per variant."""

    stem: str
    """File stem of the PNG and CSVs (``<stem>.png``, ``<stem>.csv``, ``<stem>_final.*``)."""
    metric: str
    """Column of ``metrics.csv`` (``eval/reward``, ``losses/value_loss``, ...)."""
    ylabel: str
    """y-axis label with its unit."""
    title: str
    """Axes title (names the paper's figure)."""
    variants: tuple[str, ...] = ()
    """Variant keys drawn, in order; empty = every variant of the experiment."""
    smooth: float = 0.0
    """Trailing moving-average window as a fraction of the points of a curve (0 = none)."""
    per_uav: bool = False
    """Divide by the number of UAVs N of each run (energy per UAV, as the paper's Fig. 6)."""
    log_y: bool = False
    """Logarithmic y axis (losses)."""
    final_fraction: float = 0.1
    """The final value of a run is its mean over this last fraction of the curve's points."""
    baselines: tuple[str, ...] = ()
    """Fixed policies (registry names, e.g. ``stay``) drawn as horizontal reference lines: their
    value of ``metric`` (an ``eval/`` metric) on the runs' fixed evaluation task set."""

    def __post_init__(self) -> None:
        if self.baselines and not self.metric.startswith("eval/"):
            raise ValueError(f"baselines need an eval/ metric, got metric {self.metric!r}")
        if not 0.0 <= self.smooth < 1.0:
            raise ValueError(f"smooth must be in [0, 1), got {self.smooth!r}")
        if not 0.0 < self.final_fraction <= 1.0:
            raise ValueError(f"final_fraction must be in (0, 1], got {self.final_fraction!r}")


# ----------------------------------------------------------------------------- statistics
def iqm(values: Array, axis: int = 0) -> Array:
    """Interquartile mean along ``axis``: the mean after trimming 25 % at each end.

    ``scipy.stats.trim_mean(values, 0.25)``, as rliable; with fewer than 4 values nothing is
    trimmed (it is the mean).
    """
    return np.asarray(trim_mean(values, 0.25, axis=axis), dtype=np.float64)


_STATISTICS: dict[str, Callable[[Array, int], Array]] = {
    "mean": lambda values, axis: np.mean(values, axis=axis),
    "iqm": iqm,
}


def bootstrap_interval(
    values: Array,
    statistic: Statistic = "mean",
    *,
    confidence: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[Array, Array]:
    """Percentile-bootstrap confidence interval of a statistic over seeds.

    Args:
        values: ``[S, ...]`` one value (or curve) per seed, float.
        statistic: ``"mean"`` or ``"iqm"`` over the seed axis.
        confidence: coverage in (0, 1).
        resamples: bootstrap resamples of the S seeds (drawn with replacement).
        seed: seed of the numpy Generator (fixed: the same data give the same interval).

    Returns:
        ``(low, high)``, each shaped ``values.shape[1:]``; both equal the statistic when S = 1.
    """
    if statistic not in _STATISTICS:
        raise ValueError(f"statistic must be one of {sorted(_STATISTICS)}, got {statistic!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    values = np.asarray(values, dtype=np.float64)
    if values.ndim < 1 or values.shape[0] < 1:
        raise ValueError(f"values must be shaped [S, ...] with S >= 1, got {values.shape}")
    function = _STATISTICS[statistic]
    seeds = values.shape[0]
    if seeds == 1:
        point = function(values, 0)
        return point, point
    index = np.random.default_rng(seed).integers(0, seeds, size=(resamples, seeds))
    if statistic == "mean":
        # The mean of a resample is counts @ values / S: no [resamples, S, ...] copy.
        counts = (index[..., None] == np.arange(seeds)).sum(axis=1)  # [resamples, S]
        flat = counts @ values.reshape(seeds, -1) / seeds
        estimates = flat.reshape(resamples, *values.shape[1:])
    else:
        estimates = function(values[index], 1)  # [resamples, ...]
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(estimates, [alpha, 100.0 - alpha], axis=0)
    return np.asarray(low), np.asarray(high)


def interval_row(values: Sequence[float] | Array, **columns: float | int | str) -> Row:
    """``columns`` plus the mean, IQM and their 95 % bootstrap intervals of per-seed ``values``.

    Columns added: ``mean``, ``ci_low``, ``ci_high`` (of the mean), ``iqm``, ``iqm_ci_low``,
    ``iqm_ci_high``, ``std`` (sample, 0 for one seed) and ``n_seeds``.
    """
    data = np.asarray(values, dtype=np.float64)
    low, high = bootstrap_interval(data, "mean")
    iqm_low, iqm_high = bootstrap_interval(data, "iqm")
    return {
        **columns,
        "mean": float(np.mean(data)),
        "ci_low": float(low),
        "ci_high": float(high),
        "iqm": float(iqm(data)),
        "iqm_ci_low": float(iqm_low),
        "iqm_ci_high": float(iqm_high),
        "std": float(np.std(data, ddof=1)) if data.size > 1 else 0.0,
        "n_seeds": int(data.size),
    }


def seed_task_interval(
    values: Array,
    *,
    confidence: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """Mean over seeds and tasks and its percentile-bootstrap interval (crossed design).

    Every seed is evaluated on the same tasks, so seeds and tasks are crossed factors: each
    resample draws S seeds and K tasks with replacement, independently (the two-way bootstrap;
    with S = 1, as for a fixed formation, it is the bootstrap over tasks). Resample counts are
    multinomial, so the resampled means are ``c_S^T V c_K / (S K)`` without copies.

    Args:
        values: ``[S, K]`` one value per seed and task.

    Returns:
        ``(mean, ci_low, ci_high)``.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or 0 in values.shape:
        raise ValueError(f"values must be shaped [S, K] with S, K >= 1, got {values.shape}")
    seeds, tasks = values.shape
    rng = np.random.default_rng(seed)
    seed_counts = rng.multinomial(seeds, np.full(seeds, 1 / seeds), size=resamples)  # [R, S]
    task_counts = rng.multinomial(tasks, np.full(tasks, 1 / tasks), size=resamples)  # [R, K]
    estimates = ((seed_counts @ values) * task_counts).sum(axis=1) / (seeds * tasks)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(estimates, [alpha, 100.0 - alpha])
    return float(values.mean()), float(low), float(high)


def smooth(values: Array, window: int) -> Array:
    """Trailing moving average along the last axis; the first points average what exists."""
    values = np.asarray(values, dtype=np.float64)
    if window <= 1:
        return values
    total = np.cumsum(values, axis=-1)
    shifted = np.zeros_like(total)
    shifted[..., window:] = total[..., :-window]
    counts = np.minimum(np.arange(1, values.shape[-1] + 1), window)
    return (total - shifted) / counts


# ----------------------------------------------------------------------------- run data
def load_metrics(run_dir: str | Path) -> dict[str, Array]:
    """``metrics.csv`` of a run as float columns (empty cells are NaN), ``epoch`` included."""
    path = Path(run_dir) / "metrics.csv"
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"no metrics in {path}")
    return {
        name: np.array(
            [float(row[name]) if row[name] not in ("", None) else math.nan for row in rows]
        )
        for name in rows[0]
    }


def num_uavs(run_dir: str | Path) -> int:
    """Swarm size N of a run (its ``config.yaml``)."""
    return int(OmegaConf.load(Path(run_dir) / "config.yaml").scenario.num_uavs)


def aligned_curves(
    run_dirs: Sequence[str | Path], metric: str, *, per_uav: bool = False
) -> tuple[Array, Array]:
    """One metric of several runs (seeds) on their common epochs.

    Returns:
        ``(epochs [T], values [S, T])``: the epochs where every run has a finite value.

    Raises:
        ValueError: no runs, a run without ``metric``, or no common epoch.
    """
    if not run_dirs:
        raise ValueError("aligned_curves needs at least one run")
    series = []
    for run_dir in run_dirs:
        metrics = load_metrics(run_dir)
        if metric not in metrics:
            raise ValueError(f"{run_dir}: metrics.csv has no column {metric!r}")
        values = metrics[metric] / (num_uavs(run_dir) if per_uav else 1.0)
        finite = np.isfinite(values)
        series.append(dict(zip(metrics["epoch"][finite].astype(int), values[finite], strict=True)))
    common = sorted(set.intersection(*(set(s) for s in series)))
    if not common:
        raise ValueError(f"runs share no epoch with a finite {metric!r}")
    values = np.array([[s[epoch] for epoch in common] for s in series])
    return np.array(common, dtype=np.float64), values


def _window(points: int, fraction: float) -> int:
    return max(1, round(fraction * points))


def curve_rows(
    groups: Mapping[str, Sequence[str | Path]],
    labels: Mapping[str, str],
    metric: str,
    *,
    smooth_fraction: float = 0.0,
    per_uav: bool = False,
) -> list[Row]:
    """Learning curves of several variants: per epoch the mean over seeds and its 95 % band.

    Args:
        groups: variant key -> run directories of its seeds (empty groups are left out).
        labels: variant key -> legend label.
        metric: column of ``metrics.csv``.
        smooth_fraction: trailing moving average over this fraction of each curve's points,
            applied per seed before the statistics.
        per_uav: divide the metric by each run's N.

    Returns:
        Rows ``key, method, metric, epoch, mean, ci_low, ci_high, n_seeds``.
    """
    rows: list[Row] = []
    for key, run_dirs in groups.items():
        if not run_dirs:
            continue
        epochs, values = aligned_curves(run_dirs, metric, per_uav=per_uav)
        values = smooth(values, _window(epochs.size, smooth_fraction))
        low, high = bootstrap_interval(values, "mean")
        mean = values.mean(axis=0)
        rows.extend(
            {
                "key": key,
                "method": labels[key],
                "metric": metric,
                "epoch": int(epoch),
                "mean": float(mean[t]),
                "ci_low": float(low[t]),
                "ci_high": float(high[t]),
                "n_seeds": int(values.shape[0]),
            }
            for t, epoch in enumerate(epochs)
        )
    return rows


def final_values(
    run_dirs: Sequence[str | Path],
    metric: str,
    *,
    fraction: float = 0.1,
    per_uav: bool = False,
) -> Array:
    """``[S]`` per-seed final value: the mean of the last ``fraction`` of each curve's points."""
    _, values = aligned_curves(run_dirs, metric, per_uav=per_uav)
    tail = _window(values.shape[1], fraction)
    return values[:, -tail:].mean(axis=1)


def final_rows(
    groups: Mapping[str, Sequence[str | Path]],
    labels: Mapping[str, str],
    metric: str,
    *,
    fraction: float = 0.1,
    per_uav: bool = False,
) -> list[Row]:
    """Final value per variant: mean and IQM over seeds with 95 % bootstrap intervals.

    Returns:
        Rows ``key, method, metric`` + the columns of :func:`interval_row`.
    """
    return [
        interval_row(
            final_values(run_dirs, metric, fraction=fraction, per_uav=per_uav),
            key=key,
            method=labels[key],
            metric=metric,
        )
        for key, run_dirs in groups.items()
        if run_dirs
    ]
