"""The study runner: train every grid once, then hand each study its finished runs.

``uavcb reproduce STUDY|all`` calls :func:`select` (the studies and their configs) and
:func:`reproduce`: first the grids of all chosen studies, merged per sweep folder so that a run
two studies need is trained once and every worker stays busy; then each study in turn computes
from its :class:`~uavcb.experiments.study.TrainedRuns`, writes its files, and the runner adds
``sources.csv`` (studies with a grid) and ``<study>_config.json`` (every study) beside them.
Runs that failed are named in :attr:`StudyOutput.failure`; the outputs are written from the
runs that finished.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, TypeVar

from uavcb.experiments.grid import Cell, Grid
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.experiments.sweep import (
    Execution,
    Sweep,
    SweepPlan,
    SweepReport,
    plan_sweep,
    run_sweeps,
)
from uavcb.plotting import save_table_csv
from uavcb.validation import InputError

__all__ = [
    "ALL",
    "StudyOutput",
    "compute_study",
    "format_plan",
    "get_study",
    "plan",
    "reproduce",
    "select",
    "train_grids",
    "write_study_config",
]

logger = logging.getLogger(__name__)

ALL = "all"
"""The name that reproduces every study."""

ConfigT = TypeVar("ConfigT")
"""A study's config type (its frozen dataclass)."""
ResultT = TypeVar("ResultT")
"""What a study's :meth:`~uavcb.experiments.study.Study.compute` returns."""

Chosen = tuple[Study[Any, Any], Any]
"""A study and its config."""


def get_study(registry: Mapping[str, Study[Any, Any]], name: str) -> Study[Any, Any]:
    """The study ``name`` of ``registry``; :class:`InputError` naming the known ones otherwise."""
    if name not in registry:
        raise InputError(f"unknown study {name!r}; known: {', '.join(registry)}, {ALL}")
    return registry[name]


def select(
    registry: Mapping[str, Study[Any, Any]],
    name: str,
    preset: str,
    overrides: Sequence[str] = (),
    seeds: int | None = None,
) -> list[Chosen]:
    """The studies ``name`` names (one, or every study for :data:`ALL`) with their configs.

    Args:
        registry: the studies by name (:data:`uavcb.studies.STUDIES`).
        name: a study's name or :data:`ALL`.
        preset: ``tiny``, ``quick`` or ``paper``.
        overrides: ``key=value`` overrides of one study's config (none with :data:`ALL`).
        seeds: the number of seeds of the studies that train runs (``None``: the preset's).

    Raises:
        InputError: an unknown study, preset or key, overrides with :data:`ALL`, or ``seeds``
            for a study that trains nothing (one line).
    """
    if name == ALL and overrides:
        raise InputError("key=value overrides apply to one study, not to all")
    studies = list(registry.values()) if name == ALL else [get_study(registry, name)]
    chosen = []
    for study in studies:
        own = list(overrides)
        if seeds is not None:
            if "seeds" in {item.name for item in fields(study.presets[preset])}:
                own.insert(0, f"seeds={seeds}")
            elif name != ALL:
                raise InputError(f"--seeds: study {study.name} trains no runs")
        chosen.append((study, study.config(preset, own)))
    return chosen


@dataclass(frozen=True)
class StudyOutput:
    """What one study produced."""

    study: str
    """The study's name."""
    out_dir: Path
    """Its folder."""
    written: list[Path]
    """The files written."""
    table: str
    """The printed summary."""
    failure: str = ""
    """One line naming the training runs that failed; empty when none did."""


def _sweeps(grids: Sequence[Grid], execution: Execution) -> list[tuple[Sweep, Execution]]:
    """The cells of ``grids``, one sweep per sweep folder (a cell several grids share, once),
    each with how it runs: ``execution``, one cell per process where a grid says
    :attr:`~uavcb.experiments.grid.Grid.alone`."""
    merged: dict[str, dict[str, Cell]] = {}
    alone: set[str] = set()
    for grid in grids:
        if grid.cells:
            merged.setdefault(grid.sweep, {}).update({cell.name: cell for cell in grid.all_cells})
            if grid.alone:
                alone.add(grid.sweep)
    return [
        (
            Sweep(name, tuple(cells.values())),
            replace(execution, batch_runs=1) if name in alone else execution,
        )
        for name, cells in merged.items()
    ]


def train_grids(grids: Sequence[Grid], context: StudyContext) -> dict[str, SweepReport]:
    """Bring every cell of ``grids`` to finished, each sweep folder once (cells that several
    grids share are trained once), the jobs of every sweep in one pool of workers; return the
    report of every sweep by name."""
    return run_sweeps(
        _sweeps(grids, context.execution), context.runs_dir, progress=context.progress
    )


def plan(chosen: Sequence[Chosen], context: StudyContext) -> dict[str, SweepPlan]:
    """What :func:`reproduce` would train for ``chosen``, per sweep (:func:`plan_sweep`): the
    finished cells, and the processes of the others; nothing is trained or written."""
    grids = [study.grid(config) for study, config in chosen]
    return {
        sweep.name: plan_sweep(sweep, context.runs_dir, execution)
        for sweep, execution in _sweeps(grids, context.execution)
    }


def format_plan(plans: Mapping[str, SweepPlan]) -> str:
    """``plans`` as text: per sweep, what is finished and one line per process (algorithm, N,
    epochs, cells and the epochs they start from), then the epochs left per algorithm and N."""
    lines = []
    for name, sweep_plan in plans.items():
        cells = sum(len(job.cells) for job in sweep_plan.jobs)
        size = sweep_plan.batch_runs
        lines.append(
            f"sweep {name} ({sweep_plan.sweep_dir}): {len(sweep_plan.finished)} cells finished, "
            f"{len(sweep_plan.failed)} failing, {cells} to train in {len(sweep_plan.jobs)} "
            f"processes, up to {size} run{'s' if size > 1 else ''} each"
        )
        lines.extend(f"  failing {result.name}: {result.error}" for result in sweep_plan.failed)
        lines.append(f"  {'process':>7}  {'algorithm':<14}{'N':>4}{'epochs':>8}{'runs':>6}  start")
        left: dict[tuple[str, int], int] = {}
        for index, job in enumerate(sweep_plan.jobs, 1):
            starts = ", ".join(
                f"{job.start_epochs.count(epoch)} at {epoch}"
                for epoch in sorted(set(job.start_epochs))
            )
            lines.append(
                f"  {index:>7}  {job.algo:<14}{job.num_uavs:>4}{job.epochs:>8}"
                f"{len(job.cells):>6}  {starts}"
            )
            key = (job.algo, job.num_uavs)
            left[key] = left.get(key, 0) + job.run_epochs
        lines.append(
            "  run-epochs left: "
            + (
                ", ".join(f"{algo} N={n}: {epochs:,}" for (algo, n), epochs in left.items())
                or "none"
            )
        )
    return "\n".join(lines) if lines else "no training runs"


def _grid_report(
    grid: Grid, reports: Mapping[str, SweepReport], context: StudyContext
) -> SweepReport:
    """The outcomes of ``grid``'s cells, out of the report of its sweep."""
    if not grid.cells:
        return SweepReport(Path(context.runs_dir), ())
    report = reports[grid.sweep]
    results = report.by_name()
    return SweepReport(report.sweep_dir, tuple(results[cell.name] for cell in grid.all_cells))


def compute_study(
    study: Study[ConfigT, ResultT], config: ConfigT, context: StudyContext
) -> ResultT:
    """Train ``study``'s grid and return what it computes from it, writing nothing (Python use
    and tests; :func:`reproduce` for the files)."""
    grid = study.grid(config)
    runs = TrainedRuns(grid, _grid_report(grid, train_grids([grid], context), context))
    return study.compute(config, runs, context)


def write_study_config(study: Study[Any, Any], config: Any, out_dir: Path) -> Path:
    """The study's resolved config as ``<out_dir>/<study>_config.json``."""
    path = out_dir / f"{study.name.replace('-', '_')}_config.json"
    path.write_text(json.dumps({"config": dataclasses.asdict(config)}, indent=2) + "\n")
    return path


def reproduce(chosen: Sequence[Chosen], context: StudyContext, out_root: Path) -> list[StudyOutput]:
    """Every chosen study: first the training runs of all of them, then each study in turn.

    Args:
        chosen: ``(study, its config)`` pairs (:func:`select`).
        context: the common context; ``context.execution.force`` retrains the runs once.
        out_root: each study writes into ``out_root / <study name>``.
    """
    grids = [study.grid(config) for study, config in chosen]
    reports = train_grids(grids, context)
    outputs = []
    for (study, config), grid in zip(chosen, grids, strict=True):
        runs = TrainedRuns(grid, _grid_report(grid, reports, context))
        result = study.compute(config, runs, context)
        out_dir = out_root / study.name
        out_dir.mkdir(parents=True, exist_ok=True)
        written = study.write(result, out_dir)
        if grid.cells:
            written.append(save_table_csv(runs.sources, out_dir / "sources.csv"))
        written.append(write_study_config(study, config, out_dir))
        for path in written:
            logger.info("wrote %s", path)
        outputs.append(
            StudyOutput(study.name, out_dir, written, study.table(result), runs.failure_message)
        )
    return outputs
