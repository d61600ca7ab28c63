"""Reproduce the paper's learning results: one command per figure or table, multi-seed.

:data:`EXPERIMENTS` maps a name to an :class:`Experiment` — its grid of variants (data, from
the experiment's module), its learning-curve figures (data) and, where a figure needs more
than curves, a function writing it:

==================  ==========================================================================
``convergence``     Fig. 5: reward versus epoch of MADDPG, IPPO, MAPPO, HATRPO, HATRPO-UCB
``energy``          Fig. 6: flight energy per UAV versus epoch (the same runs)
``table3``          Table III: two-BS mission rate and energy per BS, LAA/RAA, paper values;
                    flight paths
``ablation``        Fig. 7a-c and Fig. 8: HATRPO-UCB without each technique
``hyperparameters`` Fig. 9a-d: critic loss under optimiser, learning rate, KL threshold, width
``all``             every experiment above (each run trained once)
==================  ==========================================================================

:func:`reproduce` crosses the experiment's variants with the seeds and a budget preset
(:data:`uavcb.experiments.sweep.PRESETS`: ``tiny``, ``quick``, ``paper``) into the cells of one
sweep ``<runs_dir>/reproduce-<preset>/`` (shared by all experiments, so a run needed twice is
trained once and an interrupted reproduction resumes), runs it on a backend, then writes every
figure as ``<out>/reproduce-<preset>/<experiment>/<stem>.png`` with ``<stem>.csv`` beside it,
plus ``sources.csv`` (which run fed which variant). Curves are the mean over seeds with a 95 %
percentile-bootstrap band; ``<stem>_final.*`` gives the final value's mean and IQM with their
intervals.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uavcb.experiments import ablation, convergence, hyperparameters, table3
from uavcb.experiments.aggregate import CurveFigure, Row, curve_rows, final_rows
from uavcb.experiments.sweep import (
    BACKENDS,
    PRESETS,
    Cell,
    Execution,
    Sweep,
    SweepReport,
    Variant,
    grid_cells,
    run_sweep,
)
from uavcb.plots import (
    palette_for,
    plot_interval_estimates,
    plot_learning_curves,
    save_table_csv,
)

__all__ = [
    "ALL",
    "ALL_DESCRIPTION",
    "CHOICES",
    "EXPERIMENTS",
    "Experiment",
    "add_arguments",
    "execution_from_args",
    "reproduce",
    "run_from_args",
    "write_experiment",
]

logger = logging.getLogger(__name__)

Outputs = Callable[[Sequence[Variant], Mapping[str, Sequence[Path]], Path], list[Path]]
"""``outputs(variants, runs by variant key, out_dir) -> paths written``."""


@dataclass(frozen=True, kw_only=True)
class Experiment:
    """A figure or table of the paper: grid, curve figures and any further outputs."""

    name: str
    """Name (``uavcb reproduce <name>``, output folder)."""
    description: str
    """One line for the CLI help."""
    variants: tuple[Variant, ...]
    """The grid (each variant runs for every seed)."""
    figures: tuple[CurveFigure, ...] = ()
    """Learning-curve figures over the variants."""
    outputs: Outputs | None = None
    """Further outputs (mission tables, formations) from the finished runs."""


EXPERIMENTS: dict[str, Experiment] = {
    experiment.name: experiment
    for experiment in (
        Experiment(
            name="convergence",
            description="paper Fig. 5: reward vs epoch of the five learners",
            variants=convergence.VARIANTS,
            figures=convergence.CONVERGENCE_FIGURES,
        ),
        Experiment(
            name="energy",
            description="paper Fig. 6: flight energy per UAV vs epoch (the Fig. 5 runs)",
            variants=convergence.VARIANTS,
            figures=convergence.ENERGY_FIGURES,
        ),
        Experiment(
            name="table3",
            description="paper Table III: two-BS mission rate and energy, LAA/RAA, flight paths",
            variants=table3.VARIANTS,
            outputs=table3.outputs,
        ),
        Experiment(
            name="ablation",
            description="paper Fig. 7-8: HATRPO-UCB without each technique",
            variants=ablation.VARIANTS,
            figures=ablation.FIGURES,
            outputs=ablation.outputs,
        ),
        Experiment(
            name="hyperparameters",
            description="paper Fig. 9: critic loss vs optimiser, learning rate, KL, width",
            variants=hyperparameters.VARIANTS,
            figures=hyperparameters.FIGURES,
        ),
    )
}
"""The reproducible experiments by name."""

ALL = "all"
"""The name that reproduces every experiment."""
ALL_DESCRIPTION = "every experiment above, each run trained once"
"""One line for the CLI help of :data:`ALL`."""
CHOICES: tuple[str, ...] = (*EXPERIMENTS, ALL)
"""Names :func:`reproduce` accepts."""


# ----------------------------------------------------------------------------- outputs
def _final_plot_rows(rows: Sequence[Row]) -> list[Row]:
    return [
        {
            "panel": name,
            "method": row["method"],
            "key": row["key"],
            "metric": row["metric"],
            "estimate": row[statistic],
            "ci_low": row[f"{prefix}ci_low"],
            "ci_high": row[f"{prefix}ci_high"],
            "n_seeds": row["n_seeds"],
        }
        for name, statistic, prefix in (("Mean", "mean", ""), ("IQM", "iqm", "iqm_"))
        for row in rows
    ]


def write_experiment(
    experiment: Experiment, runs: Mapping[str, Sequence[Path]], out_dir: Path
) -> list[Path]:
    """Write an experiment's figures and tables from its finished runs.

    Args:
        experiment: the experiment.
        runs: variant key -> finished run directories (one per seed; a variant without runs
            is left out of every figure).
        out_dir: the experiment's output folder.

    Returns:
        The files written.
    """
    labels = {variant.key: variant.label for variant in experiment.variants}
    colors = palette_for([variant.label for variant in experiment.variants])
    written: list[Path] = []
    for figure in experiment.figures:
        keys = figure.variants or tuple(labels)
        groups = {key: list(runs.get(key, ())) for key in keys}
        if not any(groups.values()):
            logger.warning("%s: no finished run; skipped", figure.stem)
            continue
        rows = curve_rows(
            groups,
            labels,
            figure.metric,
            smooth_fraction=figure.smooth,
            per_uav=figure.per_uav,
        )
        written.extend(
            plot_learning_curves(
                rows,
                out_dir / f"{figure.stem}.png",
                ylabel=figure.ylabel,
                title=figure.title,
                log_y=figure.log_y,
                colors=colors,
            )
        )
        final = final_rows(
            groups, labels, figure.metric, fraction=figure.final_fraction, per_uav=figure.per_uav
        )
        written.extend(
            plot_interval_estimates(
                _final_plot_rows(final),
                out_dir / f"{figure.stem}_final.png",
                title=f"{figure.title}\nfinal value (mean of the last {figure.final_fraction:.0%}"
                " of each run), over seeds with 95 % bootstrap CIs",
                xlabel=figure.ylabel,
                colors=colors,
            )
        )
    if experiment.outputs is not None:
        written.extend(experiment.outputs(experiment.variants, runs, out_dir))
    return written


def _sources(
    experiment: Experiment, cells: Mapping[str, list[Cell]], report: SweepReport
) -> list[Row]:
    results = report.by_name()
    return [
        {
            "key": variant.key,
            "method": variant.label,
            "seed": cell.seed,
            "cell": cell.name,
            "run_dir": results[cell.name].run_dir,
            "outcome": results[cell.name].outcome,
            "error": results[cell.name].error,
        }
        for variant in experiment.variants
        for cell in cells[variant.key]
    ]


# ----------------------------------------------------------------------------- the command
def reproduce(
    name: str,
    preset: str,
    seeds: int | None,
    out: Path,
    runs_dir: Path,
    execution: Execution | None = None,
    *,
    progress: bool = True,
) -> Path:
    """Train (or resume, or skip) every run an experiment needs, then write its outputs.

    Args:
        name: one of :data:`CHOICES`.
        preset: a budget preset of :data:`uavcb.experiments.sweep.PRESETS`.
        seeds: seeds 0 .. seeds - 1; ``None`` = the preset's number.
        out: output root; files go to ``out / "reproduce-<preset>" / <experiment>``.
        runs_dir: root of run directories; runs go to ``runs_dir / "reproduce-<preset>"``.
        execution: backend, workers and retraining (default: local worker processes, one
            per core, finished runs skipped).
        progress: show a progress bar over runs.

    Returns:
        The output folder: the experiment's, or the preset's for ``all``.

    Raises:
        ValueError: an unknown experiment, preset or backend, or ``seeds < 1`` (one line).
        SweepFailed: some runs failed (after the outputs of the others were written); the
            message names each failed run and its error.
    """
    if name != ALL and name not in EXPERIMENTS:
        names = ", ".join((*EXPERIMENTS, ALL))
        raise ValueError(f"experiment must be one of {names}, got {name!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    budget = PRESETS[preset]
    count = budget.seeds if seeds is None else seeds
    chosen = list(EXPERIMENTS.values()) if name == ALL else [EXPERIMENTS[name]]
    grids = {
        experiment.name: grid_cells(experiment.variants, budget, count) for experiment in chosen
    }
    cells = dict.fromkeys(
        cell for grid in grids.values() for variant_cells in grid.values() for cell in variant_cells
    )
    report = run_sweep(
        Sweep(f"reproduce-{budget.name}", tuple(cells)),
        runs_dir,
        execution,
        progress=progress,
    )
    root = Path(out) / f"reproduce-{budget.name}"
    for experiment in chosen:
        grid = grids[experiment.name]
        runs = report.finished_runs(grid)
        out_dir = root / experiment.name
        written = write_experiment(experiment, runs, out_dir)
        written.append(save_table_csv(_sources(experiment, grid, report), out_dir / "sources.csv"))
        for path in written:
            logger.info("wrote %s", path)
    report.raise_for_failures()
    return root if name == ALL else root / name


def _parameter(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key.strip(), json.loads(value)
    except ValueError:
        return key.strip(), value


def add_arguments(parser: argparse.ArgumentParser, *, positional: bool = True) -> None:
    """Add the options of :func:`reproduce` to ``parser`` (read back by :func:`run_from_args`).

    Args:
        parser: the (sub)command's parser.
        positional: add the experiment name as a positional argument (one ``reproduce``
            command); ``False`` when each experiment is its own subcommand.
    """
    if positional:
        parser.add_argument(
            "experiment",
            choices=CHOICES,
            help="; ".join(f"{e.name}: {e.description}" for e in EXPERIMENTS.values())
            + f"; {ALL}: {ALL_DESCRIPTION}",
        )
    parser.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default="quick",
        help="training budget: "
        + "; ".join(f"{p.name}: {p.description}" for p in PRESETS.values())
        + " (default: quick)",
    )
    parser.add_argument(
        "--seeds", type=int, default=None, help="number of seeds (default: the preset's)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), help="output root (default: results/)"
    )
    parser.add_argument(
        "--runs-dir", type=Path, default=Path("runs"), help="runs root (default: runs/)"
    )
    parser.add_argument(
        "--backend",
        choices=tuple(BACKENDS),
        default="local",
        help="where runs execute: serial (this process), local (worker processes), ray, "
        "slurm (submitit) (default: local)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: CPU count)"
    )
    parser.add_argument(
        "--address", default=None, help="Ray cluster address (default: a local Ray instance)"
    )
    parser.add_argument(
        "--cluster",
        choices=("slurm", "local", "debug"),
        default=None,
        help="submitit cluster of the slurm backend (default: Slurm when available)",
    )
    parser.add_argument(
        "--slurm-parameter",
        dest="slurm_parameters",
        type=_parameter,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra submitit parameter, e.g. slurm_partition=gpu (repeatable)",
    )
    parser.add_argument(
        "--timeout-min", type=int, default=24 * 60, help="Slurm job time limit (min)"
    )
    parser.add_argument("--force", action="store_true", help="retrain every run from scratch")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def execution_from_args(args: argparse.Namespace) -> Execution:
    """The sweep :class:`Execution` of the options of :func:`add_arguments` (for the studies
    that reuse those options with their own presets)."""
    return Execution(
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        cluster=args.cluster,
        slurm_parameters=dict(args.slurm_parameters),
        timeout_min=args.timeout_min,
        force=args.force,
    )


def run_from_args(args: argparse.Namespace, name: str | None = None) -> Path:
    """:func:`reproduce` with the options of :func:`add_arguments`; ``name`` (default
    ``args.experiment``) is the experiment."""
    return reproduce(
        name or args.experiment,
        args.preset,
        args.seeds,
        args.out,
        args.runs_dir,
        execution_from_args(args),
        progress=not args.no_progress,
    )
