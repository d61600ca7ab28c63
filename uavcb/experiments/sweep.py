"""Sweeps: a grid of training runs as data, run on worker processes, Ray or Slurm, resumable.

A sweep is a list of :class:`Cell` s — (algorithm, dotted overrides, seed, name) — and each cell
is an ordinary training run (:func:`uavcb.runs.build_config` + :func:`uavcb.runs.train`) in
``<runs_dir>/<sweep name>/<cell name>/``. Running a sweep again is safe and cheap:

* a cell whose ``summary.json`` says ``finished`` and whose saved config equals the cell's
  config is skipped;
* a cell with a checkpoint but no finish (interrupted) is resumed (``train(resume=True)``);
* a cell whose directory holds a different config, or no checkpoint, is trained again from
  scratch (``force``), with a log line saying so.

With ``Execution(batch_runs=R)``, cells of a batched learner that differ only in their seed
(and values that share every shape, such as the reward's weights and scales, KL radii and
learning rates:
:func:`uavcb.runs.loop.batch_values`) train together, up to R in one process
(:func:`uavcb.runs.loop.train_runs`), each still into its own ordinary run directory, skipped,
resumed or restarted as above; the default 1 trains each cell alone (bit for bit a run
alone's numbers; a batch agrees to float rounding, docs/assumptions.md).

So an interrupted sweep resumes where it stopped. A failing cell (bad override, a crash in the
run) is reported as ``<cell name>: <one-line error>`` and does not stop the other cells. A cell
runs under its run directory's lock (:func:`uavcb.runs.lock.run_lock`, the one ``uavcb train``
takes), so two sweeps sharing a runs folder, or a sweep and a hand-started ``uavcb train``, never
train the same run at once: a sweep that finds a cell busy goes on with its other cells and
waits for the busy ones at the end (then skips them, finished, or trains them if the other
process died), so its outputs never lack a cell another process was still training.

Backends (:data:`BACKENDS`):

* ``serial`` — in this process, one cell after the other (debugging, tests);
* ``local`` (default) — a pool of spawned worker processes, ``workers`` = ``os.cpu_count()``,
  a fresh process per cell (Python >= 3.11; on 3.10 a worker runs several cells);
* ``ray`` — one Ray task per cell (``num_cpus=1``, a fresh worker process each) on
  ``ray.init(address=...)``, a local instance of ``workers`` CPUs when no address is given
  (extra ``uavcb[ray]``);
* ``slurm`` — one submitit job per cell, submitted as a job array (extra ``uavcb[slurm]``;
  its logs in ``<runs_dir>/.submitit/``);
  ``cluster="local"`` runs the jobs as local processes, ``"debug"`` in this process.

The ``local`` backend spawns its workers: a script that calls :func:`run_sweep` needs the usual
``if __name__ == "__main__":`` guard (the ``uavcb`` command has it). Every worker runs torch on
one intra-op thread (docs/design.md: small networks lose much under contention with more), so the
sweep parallelises across processes. A fresh process per cell makes the peak memory a run
records (``summary.json``, :func:`uavcb.runs.memory_usage`) its own.

The cells come from a study's grid (:mod:`uavcb.experiments.grid`). :func:`run_sweeps` runs
several sweeps on one backend at once (``uavcb reproduce all``: every study's sweep in one
pool, so that no worker waits for another sweep's last job).
"""

from __future__ import annotations

import concurrent.futures
import json
import logging
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from tqdm import tqdm

from uavcb.experiments.grid import Cell
from uavcb.registry import get_algorithm
from uavcb.runs import (
    ConfigError,
    TrainConfig,
    config_to_yaml,
    load_config,
    train_runs,
)
from uavcb.runs.lock import RunBusy, RunLock, run_lock
from uavcb.runs.loop import batch_group
from uavcb.runs.store import checkpoint_epoch
from uavcb.validation import InputError

__all__ = [
    "BACKENDS",
    "CellResult",
    "Execution",
    "Sweep",
    "PlannedJob",
    "SweepFailed",
    "SweepPlan",
    "SweepReport",
    "cell_status",
    "plan_sweep",
    "run_cell",
    "run_cells",
    "run_sweep",
    "run_sweeps",
]

logger = logging.getLogger(__name__)

Outcome = Literal["skipped", "trained", "resumed", "failed"]
"""What became of a cell."""
Status = Literal["finished", "resume", "fresh", "restart"]
"""What a cell needs: nothing, resuming its checkpoint, a first run, or a run from scratch over
a stale directory."""


# ----------------------------------------------------------------------------- the sweep
@dataclass(frozen=True)
class Sweep:
    """A named list of cells; names are unique."""

    name: str
    """Sweep name: the folder ``<runs_dir>/<name>``."""
    cells: tuple[Cell, ...]
    """The runs."""

    def __post_init__(self) -> None:
        seen: dict[str, Cell] = {}
        for cell in self.cells:
            if seen.setdefault(cell.name, cell) != cell:
                raise ValueError(f"cells: two different cells are named {cell.name!r}")


# ----------------------------------------------------------------------------- one cell
@dataclass(frozen=True)
class CellResult:
    """What became of one cell."""

    name: str
    """Cell name."""
    outcome: Outcome
    """Already finished, trained (from scratch), resumed from its checkpoint, or failed."""
    run_dir: str
    """The cell's run directory."""
    error: str = ""
    """One-line error of a failed cell."""
    wall_s: float = 0.0
    """Wall time of this attempt [s]."""
    pid: int = 0
    """Process id that ran the cell (0 when skipped)."""
    busy: bool = False
    """It failed because another process was running it (:class:`~uavcb.runs.lock.RunBusy`)."""

    @property
    def ok(self) -> bool:
        """The cell's run is finished."""
        return self.outcome != "failed"


def _comparable(config: TrainConfig) -> str:
    # Where a run lives is not part of what it computes.
    return config_to_yaml(replace(config, name="", runs_dir=""))


def _same_config(path: Path, config: TrainConfig) -> bool:
    """Whether the ``config.yaml`` at ``path`` describes ``config`` (name and place aside)."""
    expected = _comparable(config)
    try:
        raw = OmegaConf.load(path)
    except (OSError, ValueError, OmegaConfBaseException):
        return False
    if isinstance(raw, DictConfig):
        raw.name, raw.runs_dir = "", ""
        if OmegaConf.to_yaml(raw) == expected:  # the usual case: written by this version
            return True
    try:  # the schema fills fields that a file of an older version lacks
        return _comparable(load_config(path)) == expected
    except ConfigError:
        return False


def cell_status(config: TrainConfig) -> Status:
    """What the run directory of ``config`` needs for the run to be finished with ``config``."""
    run_dir = config.run_dir
    if not run_dir.exists() or not any(run_dir.iterdir()):
        return "fresh"
    if not _same_config(run_dir / "config.yaml", config):
        return "restart"
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        summary = {}
    if isinstance(summary, dict) and "finished" in summary:
        return "finished"
    if (run_dir / "checkpoints" / "latest.pt").is_file():
        return "resume"
    return "restart"


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


def run_cell(
    cell: Cell,
    sweep_dir: str,
    force: bool = False,
    config: TrainConfig | None = None,
    wait: bool = False,
) -> CellResult:
    """Bring one cell to finished (:func:`run_cells` of one cell); never raises for a failed
    run."""
    return run_cells([cell], sweep_dir, force, None if config is None else [config], wait)[0]


def run_cells(
    cells: Sequence[Cell],
    sweep_dir: str,
    force: bool = False,
    configs: Sequence[TrainConfig] | None = None,
    wait: bool = False,
) -> list[CellResult]:
    """Bring cells to finished (train, resume or skip), those that need the same start epoch as
    one batch (:func:`~uavcb.runs.loop.train_runs`); never raises for a failed run.

    Runs on whatever process the backend chose, with one torch thread. ``configs`` are the
    cells' configs when the caller has resolved them already (``cell.config(sweep_dir)``); the
    cells differ only in what a batch may differ in (:func:`~uavcb.runs.loop.batch_group`) when
    there are several. Each cell's run directory is locked (:func:`~uavcb.runs.lock.run_lock`)
    from before its status is read until its training ends, the lock passed on to the
    training: a cell another process is running (another sweep, a ``uavcb train`` by hand)
    fails as :class:`~uavcb.runs.lock.RunBusy`, or, with ``wait``, is waited for; the others go
    on.
    """
    torch.set_num_threads(1)
    start = time.perf_counter()
    results: dict[int, CellResult] = {}

    def failed(index: int, error: BaseException) -> None:
        results[index] = CellResult(
            cells[index].name,
            "failed",
            str(Path(sweep_dir) / cells[index].name),
            _one_line(error),
            time.perf_counter() - start,
            os.getpid(),
            busy=isinstance(error, RunBusy),
        )

    resolved: dict[int, TrainConfig] = {}
    for index, cell in enumerate(cells):
        try:
            resolved[index] = configs[index] if configs else cell.config(Path(sweep_dir))
        except Exception as error:  # noqa: BLE001 - any failure of a cell is reported
            failed(index, error)
    with ExitStack() as held:
        locks: dict[int, RunLock] = {}
        batches: dict[tuple[bool, int], list[int]] = {}  # (resuming, start epoch) -> cells
        for index, config in resolved.items():
            try:
                locks[index] = held.enter_context(run_lock(config.run_dir, wait=wait))
                status = "restart" if force else cell_status(config)
                if status == "finished":
                    results[index] = CellResult(
                        cells[index].name, "skipped", str(Path(sweep_dir) / cells[index].name)
                    )
                    continue
                if status == "restart":
                    logger.warning(
                        "%s: stale or incomplete run directory; training anew", config.run_dir
                    )
                resuming = status == "resume"
                epoch = checkpoint_epoch(config.run_dir) if resuming else 0
                batches.setdefault((resuming, epoch), []).append(index)
            except Exception as error:  # noqa: BLE001
                failed(index, error)
        for (resuming, _), indices in batches.items():
            try:
                train_runs(
                    [resolved[index] for index in indices],
                    resume=resuming,
                    force=not resuming,
                    progress=False,
                    locks=[locks[index] for index in indices],
                )
            except Exception as error:  # noqa: BLE001 - any failure of a cell is reported
                for index in indices:
                    failed(index, error)
                continue
            outcome: Outcome = "resumed" if resuming else "trained"
            for index in indices:
                results[index] = CellResult(
                    cells[index].name,
                    outcome,
                    str(Path(sweep_dir) / cells[index].name),
                    "",
                    time.perf_counter() - start,
                    os.getpid(),
                )
    return [results[index] for index in range(len(cells))]


# ----------------------------------------------------------------------------- backends
@dataclass(frozen=True, kw_only=True)
class Execution:
    """Where and how the cells of a sweep run."""

    backend: str = "local"
    """One of :data:`BACKENDS`."""
    workers: int | None = None
    """Parallel cells: local pool size / CPUs of a local Ray instance / Slurm array
    parallelism; ``None`` = ``os.cpu_count()``."""
    address: str | None = None
    """Ray cluster address (``ray.init(address=...)``); ``None`` starts a local instance."""
    cluster: str | None = None
    """submitit cluster: ``None`` (auto: Slurm when present), ``"slurm"``, ``"local"`` or
    ``"debug"``."""
    slurm_parameters: Mapping[str, Any] = field(default_factory=dict)
    """Extra ``executor.update_parameters(...)`` of the Slurm backend (e.g.
    ``slurm_partition``)."""
    timeout_min: int = 24 * 60
    """Time limit of one Slurm / submitit job [min]."""
    poll_s: float = 1.0
    """How often the Slurm backend polls its jobs [s]."""
    force: bool = False
    """Train every cell again from scratch, finished or not."""
    wait_for_busy: bool = False
    """Wait for a cell another process is running instead of failing it as busy
    (:func:`run_sweep` sets it for its second pass over the cells it found busy)."""
    batch_runs: int = 1
    """Most cells trained in one process as one batch: cells of a batched learner that differ
    only in seed and :func:`uavcb.runs.loop.batch_values` (:func:`uavcb.runs.loop.train_runs`);
    1 = one cell per process."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise InputError(f"backend must be one of {sorted(BACKENDS)}, got {self.backend!r}")
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise InputError(f"workers must be an integer >= 1, got {self.workers!r}")
        if not isinstance(self.batch_runs, int) or self.batch_runs < 1:
            raise InputError(f"batch_runs must be an integer >= 1, got {self.batch_runs!r}")
        if self.cluster not in (None, "slurm", "local", "debug"):
            raise InputError(
                f"cluster must be None, 'slurm', 'local' or 'debug', got {self.cluster!r}"
            )
        if self.timeout_min < 1 or self.poll_s <= 0:
            raise InputError(
                f"timeout_min must be >= 1 and poll_s > 0, got {self.timeout_min!r}, "
                f"{self.poll_s!r}"
            )

    @property
    def num_workers(self) -> int:
        """Resolved number of parallel cells."""
        return self.workers or os.cpu_count() or 1


Batch = tuple[tuple[Cell, TrainConfig], ...]
"""Cells and their resolved configs (resolved once, by the sweep) that one process trains:
one cell, or a batch of cells that differ only in seed and batch values
(:attr:`Execution.batch_runs`)."""


@dataclass(frozen=True)
class Job:
    """What one process trains: a batch of cells of one sweep."""

    sweep_dir: Path
    """The sweep's folder."""
    cells: Batch
    """The cells with their resolved configs."""


Report = Callable[[Job, CellResult], None]
"""Called with each cell's result and the job it belonged to."""
Backend = Callable[[Sequence[Job], Execution, Report], None]


def _failed(cell: Cell, sweep_dir: Path, error: BaseException) -> CellResult:
    return CellResult(cell.name, "failed", str(sweep_dir / cell.name), _one_line(error))


def _cell_args(
    job: Job, execution: Execution
) -> tuple[list[Cell], str, bool, list[TrainConfig], bool]:
    """:func:`run_cells`' arguments for one job (plain values: they travel to other
    processes)."""
    cells = [cell for cell, _ in job.cells]
    configs = [config for _, config in job.cells]
    return cells, str(job.sweep_dir), execution.force, configs, execution.wait_for_busy


def _report_all(job: Job, report: Report, run: Callable[[], list[CellResult]]) -> None:
    """Report each cell's result of ``run()``, or its error for every cell of ``job``."""
    try:
        results = run()
    except Exception as error:  # noqa: BLE001 - a dead worker fails its cells only
        results = [_failed(cell, job.sweep_dir, error) for cell, _ in job.cells]
    for result in results:
        report(job, result)


def _batches(todo: Sequence[tuple[Cell, TrainConfig]], batch_runs: int) -> list[Batch]:
    """The cells to train, as batches of at most ``batch_runs`` cells of a batched learner that
    differ only in seed and the values a batch may differ in
    (:func:`~uavcb.runs.loop.batch_group`; in the sweep's order of their first cell)."""
    batches: dict[str, list[tuple[Cell, TrainConfig]]] = {}
    for index, (cell, config) in enumerate(todo):
        batched = batch_runs > 1 and get_algorithm(config.algo).batched
        key = _comparable(batch_group(config)) if batched else f"cell {index}"
        batches.setdefault(key, []).append((cell, config))
    return [
        tuple(batch[start : start + batch_runs])
        for batch in batches.values()
        for start in range(0, len(batch), batch_runs)
    ]


def _run_serial(jobs: Sequence[Job], execution: Execution, report: Report) -> None:
    threads = torch.get_num_threads()
    try:
        for job in jobs:
            for result in run_cells(*_cell_args(job, execution)):
                report(job, result)
    finally:
        torch.set_num_threads(threads)


def _init_worker() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)


def _run_local(jobs: Sequence[Job], execution: Execution, report: Report) -> None:
    workers = min(execution.num_workers, len(jobs))
    context = multiprocessing.get_context("spawn")
    # One cell per process (3.11+). Exactly 1: a larger limit can deadlock (CPython gh-115634).
    fresh: dict[str, Any] = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_init_worker, **fresh
    )
    try:
        futures = {pool.submit(run_cells, *_cell_args(job, execution)): job for job in jobs}
        for future in concurrent.futures.as_completed(futures):
            _report_all(futures[future], report, future.result)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(jobs: Sequence[Job], execution: Execution, report: Report) -> None:
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(
            address=execution.address,
            num_cpus=execution.num_workers if execution.address is None else None,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
        )
    try:
        remote: Any = ray.remote(num_cpus=1, max_retries=0, max_calls=1)(run_cells)
        pending = {remote.remote(*_cell_args(job, execution)): job for job in jobs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                _report_all(pending.pop(ref), report, partial(ray.get, ref))
    finally:
        if started:
            ray.shutdown()


def _run_slurm(jobs: Sequence[Job], execution: Execution, report: Report) -> None:
    import submitit

    sweeps = sorted({job.sweep_dir.name for job in jobs})
    # one array for every sweep's jobs: its logs beside the sweeps (the runs folder)
    executor = submitit.AutoExecutor(
        folder=jobs[0].sweep_dir.parent / ".submitit" / "%j", cluster=execution.cluster
    )
    executor.update_parameters(
        name="+".join(sweeps),
        timeout_min=execution.timeout_min,
        cpus_per_task=1,
        slurm_array_parallelism=execution.num_workers,
        **dict(execution.slurm_parameters),
    )
    with executor.batch():
        submitted = [executor.submit(run_cells, *_cell_args(job, execution)) for job in jobs]
    by_job = {id(slurm): job for slurm, job in zip(submitted, jobs, strict=True)}
    for slurm in submitit.helpers.as_completed(submitted, poll_frequency=execution.poll_s):
        _report_all(by_job[id(slurm)], report, slurm.result)


BACKENDS: dict[str, Backend] = {
    "serial": _run_serial,
    "local": _run_local,
    "ray": _run_ray,
    "slurm": _run_slurm,
}
"""Sweep backends by name."""


# ----------------------------------------------------------------------------- the sweep
class SweepFailed(RuntimeError):
    """Some cells of a sweep failed; the message names them (one line)."""


@dataclass(frozen=True)
class SweepReport:
    """The outcome of every cell of a sweep, in the sweep's order."""

    sweep_dir: Path
    """``<runs_dir>/<sweep name>``."""
    results: tuple[CellResult, ...]
    """One per cell."""

    def by_name(self) -> dict[str, CellResult]:
        """Results by cell name."""
        return {result.name: result for result in self.results}

    def finished_runs(self, grid: Mapping[str, Sequence[Cell]]) -> dict[str, list[Path]]:
        """Variant key -> run directories of the grid's cells that finished (seed order)."""
        results = self.by_name()
        return {
            key: [Path(results[cell.name].run_dir) for cell in cells if results[cell.name].ok]
            for key, cells in grid.items()
        }

    @property
    def failures(self) -> tuple[CellResult, ...]:
        """The failed cells."""
        return tuple(result for result in self.results if not result.ok)

    @property
    def failure_message(self) -> str:
        """One line naming each failed cell and its error; empty when none failed."""
        if not self.failures:
            return ""
        listed = "; ".join(f"{result.name}: {result.error}" for result in self.failures)
        return f"{len(self.failures)} of {len(self.results)} cells failed: {listed}"

    def raise_for_failures(self) -> None:
        """Raise :class:`SweepFailed` naming the failed cells, if any."""
        if self.failures:
            raise SweepFailed(self.failure_message)


def _todo(
    sweep: Sweep, sweep_dir: Path, execution: Execution
) -> tuple[dict[str, CellResult], list[tuple[Cell, TrainConfig]]]:
    """The cells that need nothing (skipped: finished) or cannot train (failed: a bad config),
    by name, and the cells to train with their resolved configs, in the sweep's order."""
    results: dict[str, CellResult] = {}
    todo: list[tuple[Cell, TrainConfig]] = []
    for cell in sweep.cells:
        try:
            config = cell.config(sweep_dir)
        except ConfigError as error:
            results[cell.name] = _failed(cell, sweep_dir, error)
            continue
        if not execution.force and cell_status(config) == "finished":
            results[cell.name] = CellResult(cell.name, "skipped", str(sweep_dir / cell.name))
        else:
            todo.append((cell, config))
    return results, todo


@dataclass(frozen=True)
class PlannedJob:
    """One process of a sweep's plan (:func:`plan_sweep`): the cells it trains as one batch."""

    algo: str
    """Their algorithm."""
    num_uavs: int
    """Their swarm size N."""
    epochs: int
    """Their budget [epochs]."""
    cells: tuple[str, ...]
    """The cells' names."""
    start_epochs: tuple[int, ...]
    """The epoch each cell starts from: its checkpoint's, 0 for a fresh or stale one."""

    @property
    def run_epochs(self) -> int:
        """Epochs left to train, summed over the cells."""
        return sum(self.epochs - start for start in self.start_epochs)


@dataclass(frozen=True)
class SweepPlan:
    """What :func:`run_sweep` would do with a sweep, before it does anything."""

    sweep_dir: Path
    """The sweep's folder."""
    finished: tuple[str, ...]
    """Cells that are finished (skipped)."""
    failed: tuple[CellResult, ...]
    """Cells that cannot train (a bad config)."""
    jobs: tuple[PlannedJob, ...]
    """The processes that train the other cells."""
    batch_runs: int
    """The most cells a process trains (:attr:`Execution.batch_runs`)."""


def plan_sweep(sweep: Sweep, runs_dir: str | Path, execution: Execution | None = None) -> SweepPlan:
    """The plan of :func:`run_sweep` for ``sweep``: which cells are finished, and how the others
    group into processes (batches) and from which epoch each starts. Reads the run folders,
    writes nothing.

    Raises:
        InputError: a corrupt checkpoint of a cell to resume.
    """
    execution = execution or Execution()
    sweep_dir = Path(runs_dir) / sweep.name
    results, todo = _todo(sweep, sweep_dir, execution)

    def start(config: TrainConfig) -> int:
        resumes = not execution.force and cell_status(config) == "resume"
        return checkpoint_epoch(config.run_dir) if resumes else 0

    jobs = tuple(
        PlannedJob(
            algo=job[0][1].algo,
            num_uavs=job[0][1].scenario.num_uavs,
            epochs=job[0][1].epochs,
            cells=tuple(cell.name for cell, _ in job),
            start_epochs=tuple(start(config) for _, config in job),
        )
        for job in _batches(todo, execution.batch_runs)
    )
    return SweepPlan(
        sweep_dir,
        tuple(name for name, result in results.items() if result.ok),
        tuple(result for result in results.values() if not result.ok),
        jobs,
        execution.batch_runs,
    )


def run_sweeps(
    sweeps: Sequence[tuple[Sweep, Execution]], runs_dir: str | Path, *, progress: bool = True
) -> dict[str, SweepReport]:
    """Bring every cell of ``sweeps`` to finished, the jobs of all of them on one backend at
    once (a worker that finishes one sweep's job takes the next job of any sweep); return each
    sweep's report by name.

    Each sweep batches its cells by its own :attr:`Execution.batch_runs`; backend, workers and
    the rest come from the first sweep's execution (the others may differ in ``batch_runs``
    only). Finished cells are skipped here, before any worker starts; cells with a bad config
    fail here too. Failures are logged (``<cell>: <error>``) and returned, never raised: call
    :meth:`SweepReport.raise_for_failures` for that.

    Raises:
        ValueError: two sweeps of one name, or executions that differ in more than
            ``batch_runs``.
    """
    if not sweeps:
        return {}
    execution = sweeps[0][1]
    names = [sweep.name for sweep, _ in sweeps]
    if len(set(names)) != len(names):
        raise ValueError(f"sweeps must have distinct names, got {names}")
    for _, other in sweeps:
        if replace(other, batch_runs=1) != replace(execution, batch_runs=1):
            raise ValueError("the sweeps of one call may differ in batch_runs only")
    results: dict[str, dict[str, CellResult]] = {}
    todo: dict[str, list[tuple[Cell, TrainConfig]]] = {}
    jobs: list[Job] = []
    for sweep, own in sweeps:
        sweep_dir = Path(runs_dir) / sweep.name
        results[sweep.name], todo[sweep.name] = _todo(sweep, sweep_dir, own)
        if todo[sweep.name]:
            sweep_dir.mkdir(parents=True, exist_ok=True)
        jobs.extend(Job(sweep_dir, batch) for batch in _batches(todo[sweep.name], own.batch_runs))
    for done in results.values():
        for result in done.values():
            if not result.ok:
                logger.error("%s: %s", result.name, result.error)
    bar = tqdm(
        total=sum(len(sweep.cells) for sweep, _ in sweeps),
        initial=sum(len(done) for done in results.values()),
        desc=" + ".join(names),
        unit="run",
        disable=not progress,
        dynamic_ncols=True,
    )
    busy: dict[str, set[str]] = {name: set() for name in names}

    def report(job: Job, result: CellResult) -> None:
        sweep = job.sweep_dir.name
        if result.busy:  # run by another process: waited for in a second pass
            logger.info("%s: %s", result.name, result.error)
            busy[sweep].add(result.name)
            return
        results[sweep][result.name] = result
        if not result.ok:
            logger.error("%s: %s", result.name, result.error)
        bar.update(1)
        bar.set_postfix(failed=sum(not r.ok for done in results.values() for r in done.values()))

    try:
        if jobs:
            BACKENDS[execution.backend](jobs, execution, report)
        waited = [
            Job(Path(runs_dir) / name, ((cell, config),))
            for name in names
            for cell, config in todo[name]
            if cell.name in busy[name]
        ]
        if waited:
            logger.info("%d cells run by another process; waiting for them", len(waited))
            BACKENDS[execution.backend](waited, replace(execution, wait_for_busy=True), report)
    finally:
        bar.close()
    return {
        sweep.name: SweepReport(
            Path(runs_dir) / sweep.name,
            tuple(results[sweep.name][cell.name] for cell in sweep.cells),
        )
        for sweep, _ in sweeps
    }


def run_sweep(
    sweep: Sweep,
    runs_dir: str | Path,
    execution: Execution | None = None,
    *,
    progress: bool = True,
) -> SweepReport:
    """Bring every cell of ``sweep`` to finished; return what became of each
    (:func:`run_sweeps` of one sweep)."""
    return run_sweeps([(sweep, execution or Execution())], runs_dir, progress=progress)[sweep.name]
