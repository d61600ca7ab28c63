"""The registry of studies: every figure and table of the paper, and the studies beyond it.

``uavcb reproduce <study>|all`` and ``uavcb reproduce --list`` are generated from
:data:`STUDIES`; a new study is one module exporting a :class:`~uavcb.experiments.study.Study` plus
one line below. :func:`reproduce` runs one study into its folder.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from uavcb.experiments.study import PRESET_NAMES, Study, StudyContext
from uavcb.experiments.sweep import Sweep, run_sweep
from uavcb.studies.ablation import ABLATION
from uavcb.studies.convergence import CONVERGENCE, ENERGY
from uavcb.studies.generalisation import GENERALISATION
from uavcb.studies.hyperparameters import HYPERPARAMETERS
from uavcb.studies.optimality_gap import OPTIMALITY_GAP
from uavcb.studies.patterns import PATTERNS
from uavcb.studies.phase_error import PHASE_ERROR
from uavcb.studies.physics_figures import ENERGY_SPEED, RATE_DISTANCE
from uavcb.studies.position_error import POSITION_ERROR
from uavcb.studies.reward_scale import REWARD_SCALE
from uavcb.studies.scaling import SCALING
from uavcb.studies.sync_energy import SYNC_ENERGY
from uavcb.studies.table3 import TABLE3
from uavcb.studies.versus_stay import VERSUS_STAY
from uavcb.validation import InputError

__all__ = [
    "ALL",
    "PRESET_NAMES",
    "STUDIES",
    "Study",
    "StudyContext",
    "StudyOutput",
    "get_study",
    "reproduce",
    "reproduce_all",
    "select",
]

logger = logging.getLogger(__name__)

STUDIES: dict[str, Study[Any, Any]] = {
    study.name: study
    for study in (
        ENERGY_SPEED,  # paper Fig. 2
        RATE_DISTANCE,  # paper Fig. 3
        CONVERGENCE,  # paper Fig. 5
        ENERGY,  # paper Fig. 6
        TABLE3,  # paper Table III
        ABLATION,  # paper Fig. 7-8
        HYPERPARAMETERS,  # paper Fig. 9
        PHASE_ERROR,  # paper Fig. 10
        SYNC_ENERGY,  # paper Fig. 11
        PATTERNS,  # beam patterns of the mission formations
        OPTIMALITY_GAP,  # beyond the paper: per-task optimisation
        POSITION_ERROR,  # beyond the paper: hover position errors
        REWARD_SCALE,  # beyond the paper: the reward's unstated scales
        SCALING,  # beyond the paper: cost and outcome vs N
        GENERALISATION,  # beyond the paper: unseen BS distances and azimuths
        VERSUS_STAY,  # beyond the paper: learners against doing nothing
    )
}
"""Every registered study by name, in the paper's order."""

ALL = "all"
"""The name that reproduces every study."""


def get_study(name: str) -> Study[Any, Any]:
    """The study ``name``; ``ValueError`` naming the known ones otherwise."""
    if name not in STUDIES:
        raise InputError(f"unknown study {name!r}; known: {', '.join(STUDIES)}, {ALL}")
    return STUDIES[name]


def select(
    name: str, preset: str, overrides: Sequence[str] = (), seeds: int | None = None
) -> list[tuple[Study[Any, Any], Any]]:
    """The studies ``name`` names (one, or every study for :data:`ALL`) with their configs.

    Args:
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
    studies = list(STUDIES.values()) if name == ALL else [get_study(name)]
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
    """One line naming what failed (training runs of a sweep); empty when nothing did."""


def reproduce(
    study: Study[Any, Any],
    config: Any,
    context: StudyContext,
    out_dir: Path,
) -> StudyOutput:
    """Run ``study`` with ``config``, write its files into ``out_dir`` and return them with the
    summary table. Training runs that fail are named in :attr:`StudyOutput.failure`; the
    outputs are written from the runs that finished."""
    result = study.run(config, context)
    written = study.write(result, Path(out_dir))
    for path in written:
        logger.info("wrote %s", path)
    return StudyOutput(
        study.name, Path(out_dir), written, study.table(result), study.failures(result)
    )


def reproduce_all(
    configs: Sequence[tuple[Study[Any, Any], Any]], context: StudyContext, out_root: Path
) -> list[StudyOutput]:
    """Every given study: first the training runs of all of them, one sweep per runs folder
    (each run trained once, every worker busy), then each study in turn.

    Args:
        configs: ``(study, its config)`` pairs.
        context: the common context; ``context.execution.force`` retrains the runs once.
        out_root: each study writes into ``out_root / <study name>``.
    """
    merged: dict[str, dict[str, Any]] = {}
    for study, config in configs:
        for sweep in study.sweeps(config, context):
            merged.setdefault(sweep.name, {}).update({cell.name: cell for cell in sweep.cells})
    for name, cells in merged.items():
        run_sweep(
            Sweep(name, tuple(cells.values())),
            context.runs_dir,
            context.execution,
            progress=context.progress,
        )
    trained = replace(context, execution=replace(context.execution, force=False))
    return [reproduce(study, config, trained, out_root / study.name) for study, config in configs]
