"""What a study is: a typed config with presets as data, the training runs it needs, what it
computes from their results, its files and its summary.

A :class:`Study` is one figure or table of the paper, or one study beyond it; the registry
:data:`uavcb.studies.STUDIES` lists them, and ``uavcb reproduce <study>`` and ``uavcb reproduce
--list`` are generated from it. A study is a subclass with four methods, called in this order by
the runner (:mod:`uavcb.experiments.runner`):

* :meth:`Study.grid` ``(config) -> Grid`` — the training runs it needs (none by default);
* :meth:`Study.compute` ``(config, runs, context) -> result`` — everything it measures, from
  the finished runs the runner hands it (:class:`TrainedRuns`; it never trains);
* :meth:`Study.write` ``(result, out_dir) -> paths`` — its figures (PNG) with their data (CSV)
  and tables;
* :meth:`Study.table` ``(result) -> str`` — the short summary printed on stdout.

The runner trains every grid once (all studies of one command together), writes
``sources.csv`` (which run fed which variant) and ``<study>_config.json`` (the resolved config)
beside the study's files, and raises the one line naming the runs that failed after the files
are written.

``presets`` are ``tiny`` (the test suite), ``quick`` (this machine, minutes to an hour) and
``paper`` (the paper's budget): instances of the study's own frozen config dataclass;
``key=value`` overrides change any field of the chosen preset (:func:`override`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Generic, TypeVar

from uavcb.experiments.grid import Grid
from uavcb.experiments.sweep import Execution, SweepReport
from uavcb.presets import STUDY_PRESETS
from uavcb.runs import TrainConfig, load_config
from uavcb.runs.config import override
from uavcb.scenario import Scenario
from uavcb.tables import Row
from uavcb.validation import InputError

__all__ = ["PRESET_NAMES", "Study", "StudyContext", "TrainedRuns"]

PRESET_NAMES = STUDY_PRESETS
"""The presets every study has, smallest first."""

ConfigT = TypeVar("ConfigT")
"""A study's config type (its frozen dataclass)."""
ResultT = TypeVar("ResultT")
"""What a study's :meth:`~uavcb.experiments.study.Study.compute` returns."""


@dataclass(frozen=True, kw_only=True)
class StudyContext:
    """Where and how the studies of one command run."""

    runs_dir: Path = Path("runs")
    """Root of the training runs of the grids."""
    execution: Execution = field(default_factory=Execution)
    """Sweep backend, workers, retraining."""
    progress: bool = True
    """Show progress bars."""


@dataclass(frozen=True)
class TrainedRuns:
    """A study's grid after the runner trained it: what the study reads."""

    grid: Grid
    """The grid the study declared."""
    report: SweepReport
    """What became of every cell of the grid."""

    @property
    def finished(self) -> dict[str, list[Path]]:
        """Variant key -> run directories of its finished cells (seed order)."""
        return self.report.finished_runs(self.grid.cells)

    @property
    def sweep_dir(self) -> Path:
        """The grid's sweep folder."""
        return self.report.sweep_dir

    def cell_config(self, key: str, seed_index: int = 0) -> TrainConfig:
        """The resolved config of a cell of variant ``key`` (finished or not)."""
        return self.grid.cells[key][seed_index].config(self.sweep_dir)

    def first_config(self) -> TrainConfig | None:
        """The saved config of the first finished run (``None`` when none finished)."""
        for run_dirs in self.finished.values():
            for run_dir in run_dirs:
                return load_config(Path(run_dir) / "config.yaml")
        return None

    @property
    def scenario(self) -> Scenario:
        """The scenario of the first finished run (the runs of a grid share it); the paper's
        default when none finished."""
        config = self.first_config()
        return Scenario() if config is None else config.scenario

    @property
    def sources(self) -> list[Row]:
        """Which run fed which variant, and what became of it (``sources.csv``)."""
        results = self.report.by_name()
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
            for variant in self.grid.variants
            for cell in self.grid.cells[variant.key]
        ]

    @property
    def failure_message(self) -> str:
        """One line naming each failed cell of the grid; empty when none failed."""
        return self.report.failure_message


class Study(ABC, Generic[ConfigT, ResultT]):
    """One registered study (see the module docstring); subclasses define :meth:`compute`,
    :meth:`write` and :meth:`table`, and :meth:`grid` when they train runs."""

    def __init__(self, *, name: str, description: str, presets: Mapping[str, ConfigT]) -> None:
        if tuple(presets) != PRESET_NAMES:
            raise ValueError(f"{name}: presets must be {PRESET_NAMES}, got {tuple(presets)}")
        self.name = name
        """``uavcb reproduce <name>`` and the output folder ``<out>/<preset>/<name>``."""
        self.description = description
        """One line for ``uavcb reproduce --list``."""
        self.presets = dict(presets)
        """``tiny``, ``quick`` and ``paper`` configs."""

    def config(self, preset: str, overrides: Sequence[str] = ()) -> ConfigT:
        """The preset's config with ``key=value`` overrides applied.

        Raises:
            InputError: an unknown preset, key or a bad value (one line).
        """
        if preset not in self.presets:
            raise InputError(f"preset must be one of {', '.join(self.presets)}, got {preset!r}")
        return override(self.presets[preset], overrides)

    def grid(self, config: ConfigT) -> Grid:
        """The training runs :meth:`compute` reads (none: a study that trains nothing)."""
        return Grid.empty()

    @abstractmethod
    def compute(self, config: ConfigT, runs: TrainedRuns, context: StudyContext) -> ResultT:
        """Everything the study measures, from the finished runs of its grid."""

    @abstractmethod
    def write(self, result: ResultT, out_dir: Path) -> list[Path]:
        """Write the figures and tables into ``out_dir``; return the files."""

    @abstractmethod
    def table(self, result: ResultT) -> str:
        """The printed summary."""
