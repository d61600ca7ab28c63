"""What a study is: a typed config with presets as data, a computation, its files and its table.

A :class:`Study` is one figure or table of the paper, or one study beyond it. The registry
:data:`uavcb.studies.STUDIES` lists them; ``uavcb reproduce <study>`` and ``uavcb reproduce
--list`` are generated from it, so a new study is one module exporting a ``STUDY`` plus one
line in the registry.

* ``presets`` — ``tiny`` (the test suite), ``quick`` (this machine, minutes to an hour),
  ``paper`` (the paper's budget): instances of the study's own frozen config dataclass;
  ``key=value`` overrides change any field of the chosen preset (:func:`override`).
* ``run(config, context) -> result`` — the computation (training sweeps go through
  :func:`uavcb.experiments.sweep.run_sweep` with the context's execution).
* ``write(result, out_dir) -> paths`` — its figures (PNG) with their data (CSV) and tables.
* ``table(result) -> str`` — the short summary printed on stdout.
* ``sweeps(config, context)`` — the training runs it needs, declared ahead so that
  ``reproduce all`` trains the runs of every study in one sweep (each run once).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, is_dataclass
from pathlib import Path
from typing import Generic, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from uavcb.experiments.sweep import Execution, Sweep
from uavcb.presets import STUDY_PRESETS
from uavcb.runs.config import one_line, structured, to_dataclass
from uavcb.validation import InputError

__all__ = ["PRESET_NAMES", "Study", "StudyContext", "override"]

PRESET_NAMES = STUDY_PRESETS
"""The presets every study has, smallest first."""

ConfigT = TypeVar("ConfigT")
ResultT = TypeVar("ResultT")


@dataclass(frozen=True, kw_only=True)
class StudyContext:
    """Where and how a study runs: the same for every study of one command."""

    preset: str = "quick"
    """Name of the chosen preset (sweeps name their run folders after it)."""
    runs_dir: Path = Path("runs")
    """Root of the training runs of sweeps."""
    execution: Execution = field(default_factory=Execution)
    """Sweep backend, workers, retraining."""
    progress: bool = True
    """Show progress bars."""


@dataclass(frozen=True, kw_only=True)
class Study(Generic[ConfigT, ResultT]):
    """One registered study (see the module docstring)."""

    name: str
    """``uavcb reproduce <name>`` and the output folder ``<out>/<preset>/<name>``."""
    description: str
    """One line for ``uavcb reproduce --list``."""
    presets: Mapping[str, ConfigT]
    """``tiny``, ``quick`` and ``paper`` configs."""
    run: Callable[[ConfigT, StudyContext], ResultT]
    """The computation."""
    write: Callable[[ResultT, Path], list[Path]]
    """Writes the figures and tables into a folder; returns the files."""
    table: Callable[[ResultT], str]
    """The printed summary."""
    sweeps: Callable[[ConfigT, StudyContext], Sequence[Sweep]] = lambda config, context: ()
    """The training sweeps ``run`` needs (none for studies that train nothing)."""
    failures: Callable[[ResultT], str] = lambda result: ""
    """One line naming what failed in ``result`` (runs of a sweep); empty when nothing did.
    The study's outputs are written from what succeeded, then the failure is raised."""

    def __post_init__(self) -> None:
        if tuple(self.presets) != PRESET_NAMES:
            raise ValueError(
                f"{self.name}: presets must be {PRESET_NAMES}, got {tuple(self.presets)}"
            )

    def config(self, preset: str, overrides: Sequence[str] = ()) -> ConfigT:
        """The preset's config with ``key=value`` overrides applied.

        Raises:
            InputError: an unknown preset, key or a bad value (one line).
        """
        if preset not in self.presets:
            raise InputError(f"preset must be one of {', '.join(self.presets)}, got {preset!r}")
        return override(self.presets[preset], overrides)


def override(config: ConfigT, overrides: Sequence[str]) -> ConfigT:
    """``config`` (a frozen dataclass) with dotted ``key=value`` overrides applied and validated
    by the dataclass's own ``__post_init__``.

    Raises:
        InputError: an override that is not ``key=value``, an unknown key, a value of the wrong
            type or one the config rejects (one line naming the key).
    """
    if not overrides:
        return config
    if not is_dataclass(config):
        raise TypeError(f"overrides need a dataclass config, got {type(config).__name__}")
    for item in overrides:
        if "=" not in item:
            raise InputError(f"override must look like key=value, got {item!r}")
    try:
        node = OmegaConf.merge(structured(config), OmegaConf.from_dotlist(list(overrides)))
        result = to_dataclass(node)
    except OmegaConfBaseException as error:
        raise InputError(one_line(error)) from error
    except ValueError as error:  # the config's own validation
        raise InputError(str(error)) from error
    return result
