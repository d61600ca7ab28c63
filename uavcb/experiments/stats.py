"""Multi-seed statistics of runs: curves with confidence bands, final values, intervals.

Following rliable (Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS
2021): a point estimate over seeds (the mean, or the interquartile mean IQM = the mean of the
middle 50 % of the seeds) with a 95 % percentile-bootstrap confidence interval obtained by
resampling the seeds with replacement (a numpy Generator with a fixed seed, 2000 resamples), so
that the same runs always give the same bands.

One interval contract serves every table and figure: :func:`interval_estimate` takes scores
``[runs]`` or ``[runs, tasks]`` and returns an :class:`Interval` (estimate, low, high, runs,
tasks, method), which a table takes as three columns (:meth:`Interval.columns`) and an interval
figure as one row (:meth:`Interval.figure_row`). Curves and per-seed summaries are tidy rows
(``dict`` of column -> value) that go unchanged into a plot and into the CSV beside it. A
power-law fit's exponent (:func:`fit_power_law`) is the one interval that is not a bootstrap: a
regression slope with its Student-t interval.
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
from scipy import stats
from scipy.stats import trim_mean

from uavcb.tables import Row

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "Interval",
    "PowerLawFit",
    "Statistic",
    "aligned_curves",
    "bootstrap_interval",
    "curve_rows",
    "final_rows",
    "final_values",
    "fit_power_law",
    "interval_estimate",
    "iqm",
    "load_metrics",
    "num_uavs",
    "summary_row",
    "smooth",
]

Statistic = Literal["mean", "iqm"]
"""Point estimate over seeds."""

BOOTSTRAP_RESAMPLES = 2000
"""Bootstrap resamples of the seeds."""
BOOTSTRAP_SEED = 20240607
"""Seed of the bootstrap's numpy Generator."""
CONFIDENCE = 0.95
"""Coverage of the confidence intervals."""

Array = NDArray[np.float64]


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


@dataclass(frozen=True)
class Interval:
    """The one interval contract of every table and figure: a point estimate over runs (and
    tasks) with its 95 % confidence interval (:func:`interval_estimate`)."""

    estimate: float
    """The point estimate (the statistic of the scores)."""
    low: float
    """Lower end of the interval."""
    high: float
    """Upper end of the interval."""
    n_runs: int
    """Runs (seeds) the estimate is over."""
    n_tasks: int
    """Tasks per run (1 for one score per run)."""
    method: str
    """How the interval was obtained (e.g. ``mean, bootstrap over runs x tasks``)."""

    def columns(self, name: str) -> Row:
        """``{name, name_ci_low, name_ci_high}``: the interval as three table columns."""
        return {name: self.estimate, f"{name}_ci_low": self.low, f"{name}_ci_high": self.high}

    def figure_row(self, **labels: float | int | str) -> Row:
        """``labels`` + ``estimate, ci_low, ci_high``: one row of an interval figure
        (:func:`uavcb.plotting.plot_interval_estimates`)."""
        return {**labels, "estimate": self.estimate, "ci_low": self.low, "ci_high": self.high}


def interval_estimate(
    scores: Sequence[float] | Array,
    statistic: Statistic = "mean",
    *,
    confidence: float = CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Interval:
    """The statistic of ``scores`` with its percentile-bootstrap interval (rliable's
    ``get_interval_estimates`` for one method).

    Args:
        scores: ``[R]`` one score per run (seed), or ``[R, K]`` one per run and task. ``[R]``:
            the runs are resampled with replacement (:func:`bootstrap_interval`). ``[R, K]``: every
            run is scored on the same K tasks, so runs and tasks are crossed factors and each
            resample draws R runs and K tasks with replacement, independently (the two-way
            bootstrap; with R = 1, as for a fixed formation, the bootstrap over tasks); resample
            counts are multinomial, so the resampled means are ``c_R^T V c_K / (R K)`` without
            copies. Only the mean is defined for ``[R, K]``.
        statistic: ``"mean"`` or ``"iqm"`` (the interquartile mean, ``[R]`` only).
        confidence: coverage in (0, 1).
        resamples: bootstrap resamples.
        seed: seed of the numpy Generator (fixed: the same scores give the same interval).

    Raises:
        ValueError: scores of another shape, an empty axis, or the IQM of ``[R, K]`` scores.
    """
    values = np.asarray(scores, dtype=np.float64)
    if values.ndim == 1 and values.size >= 1:
        low, high = bootstrap_interval(
            values, statistic, confidence=confidence, resamples=resamples, seed=seed
        )
        point = float(_STATISTICS[statistic](values, 0))
        method = f"{statistic}, bootstrap over runs"
        return Interval(point, float(low), float(high), values.size, 1, method)
    if values.ndim != 2 or 0 in values.shape:
        raise ValueError(f"scores must be shaped [R] or [R, K], R, K >= 1, got {values.shape}")
    if statistic != "mean":
        raise ValueError(f"[R, K] scores have a mean interval only, got statistic {statistic!r}")
    runs, tasks = values.shape
    rng = np.random.default_rng(seed)
    run_counts = rng.multinomial(runs, np.full(runs, 1 / runs), size=resamples)  # [B, R]
    task_counts = rng.multinomial(tasks, np.full(tasks, 1 / tasks), size=resamples)  # [B, K]
    estimates = ((run_counts @ values) * task_counts).sum(axis=1) / (runs * tasks)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(estimates, [alpha, 100.0 - alpha])
    method = "mean, bootstrap over runs x tasks"
    return Interval(float(values.mean()), float(low), float(high), runs, tasks, method)


def summary_row(values: Sequence[float] | Array, **columns: float | int | str) -> Row:
    """``columns`` plus the mean and the IQM of independent ``values`` (one per seed, or per task
    of one method) with their intervals (:func:`interval_estimate` of each).

    Columns added: ``mean``, ``ci_low``, ``ci_high`` (of the mean), ``iqm``, ``iqm_ci_low``,
    ``iqm_ci_high``, ``std`` (sample, 0 for one seed) and ``n_seeds``.
    """
    data = np.asarray(values, dtype=np.float64)
    mean, middle = interval_estimate(data, "mean"), interval_estimate(data, "iqm")
    return {
        **columns,
        "mean": mean.estimate,
        "ci_low": mean.low,
        "ci_high": mean.high,
        **middle.columns("iqm"),
        "std": float(np.std(data, ddof=1)) if data.size > 1 else 0.0,
        "n_seeds": int(data.size),
    }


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
        Rows ``key, method, metric`` + the columns of :func:`summary_row`.
    """
    return [
        summary_row(
            final_values(run_dirs, metric, fraction=fraction, per_uav=per_uav),
            key=key,
            method=labels[key],
            metric=metric,
        )
        for key, run_dirs in groups.items()
        if run_dirs
    ]


# ----------------------------------------------------------------------------- power laws
@dataclass(frozen=True)
class PowerLawFit:
    """Least-squares fit of ``log y = log a + k log N``."""

    slope: Interval
    """Exponent k with its Student-t interval (NaN ends with fewer than 3 points)."""
    intercept: float
    """``log a`` (natural log)."""
    r2: float
    """Coefficient of determination in log-log space."""

    @property
    def points(self) -> int:
        """Points fitted."""
        return self.slope.n_runs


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
    slope = Interval(
        float(fit.slope), float(low), float(high), x.size, 1, "least-squares slope, t interval"
    )
    return PowerLawFit(slope, float(fit.intercept), float(fit.rvalue**2))
