"""A per-task reference for any scenario (``uavcb reference``): should *my* swarm fly or stay?

On the ``study`` task set of a scenario (:func:`~uavcb.experiments.tasks.study_task_set`, the
optimality-gap study's tasks for the paper's scenario), every method decides once per task and
is scored by the references' objective (:class:`~uavcb.optimise.BatchObjective`: the reward per
agent of paper Eq. 14 after the C5 safety layer, under the scenario's hover error its
closed-form expectation):

* stay, the geometric baselines and the given runs (deterministic decisions, deployed:
  :func:`~uavcb.evaluate.baseline_decisions`, :func:`~uavcb.evaluate.run_decisions`, which
  refuse a run trained on another scenario, the hover error aside);
* the global reference (:func:`~uavcb.optimise.global_search` with the hover error off, then
  exposed to it) and, under a hover error, the robust reference
  (:func:`~uavcb.optimise.robust.robust_references`: the global search re-run for the expected
  reward with the error-free reference among its starts, as in the position-error study).

Printed side by side, each with its mean reward, its difference to stay and its reward as a
percentage of the best reference's (the robust one under a hover error); written as
``reference.csv`` (means), ``reference_tasks.csv`` (per method and task) and
``reference_config.json``, never over existing files.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from uavcb.evaluate import MethodDecisions, baseline_decisions, run_decisions
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import TINY_GLOBAL_SEARCH, BatchObjective, GlobalSearchConfig, global_search
from uavcb.optimise.robust import ROBUST, decision_array, robust_references
from uavcb.plotting import save_table_csv
from uavcb.runs.config import override
from uavcb.runs.policy import load_policy
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table
from uavcb.validation import InputError, check_int

__all__ = [
    "GLOBAL",
    "REFERENCE_PRESETS",
    "ReferenceConfig",
    "ReferenceResult",
    "compute_reference",
    "format_reference",
    "check_runs",
    "reference_config",
    "write_reference",
]

GLOBAL = "global"
"""Label of the error-free global reference (``ROBUST`` labels the one re-optimised for the
expected reward under the hover error)."""
_OUTPUTS = ("reference.csv", "reference_tasks.csv", "reference_config.json")


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig:
    """What ``uavcb reference`` computes (``key=value`` changes any field)."""

    scenario: Scenario = field(default_factory=Scenario)
    """The scenario of the tasks (a run's when runs are given), any field by
    ``scenario.<key>=value``, its hover error included."""
    tasks: int = 12
    """Tasks T of the ``study`` task set."""
    task_seed: int = 31415
    """Seed of the task set (the optimality-gap study's)."""
    baselines: tuple[str, ...] = ("laa", "raa")
    """Geometric baselines scored beside stay."""
    global_search: GlobalSearchConfig = field(default_factory=GlobalSearchConfig)
    """The global reference's search (per task)."""
    robust_search: GlobalSearchConfig = field(
        default_factory=lambda: GlobalSearchConfig(budget=8_000, restarts=2)
    )
    """The robust reference's search under a hover error (per task)."""

    def __post_init__(self) -> None:
        check_int(self, "tasks")
        check_int(self, "task_seed", minimum=0)


REFERENCE_PRESETS: dict[str, ReferenceConfig] = {
    "tiny": ReferenceConfig(
        tasks=3, global_search=TINY_GLOBAL_SEARCH, robust_search=TINY_GLOBAL_SEARCH
    ),
    "quick": ReferenceConfig(),
}
"""Budgets: ``tiny`` (tests, seconds) and ``quick`` (3e4 evaluations per task, ~1 min for 12
tasks of 16 UAVs on one core; a 915 MHz scenario of 8 UAVs, 4 tasks took ~10 s)."""


def reference_config(preset: str, runs: list[str], overrides: list[str]) -> ReferenceConfig:
    """The preset, on the first run's scenario when runs are given, with ``key=value``
    ``overrides`` (``scenario.<key>`` included).

    Raises:
        InputError: an unknown preset, key or bad value (naming the key).
    """
    if preset not in REFERENCE_PRESETS:
        raise InputError(f"preset must be one of {sorted(REFERENCE_PRESETS)}, got {preset!r}")
    config = REFERENCE_PRESETS[preset]
    if runs:
        config = replace(config, scenario=load_policy(runs[0]).config.scenario)
    return override(config, overrides)


@dataclass(frozen=True)
class ReferenceResult:
    """Every method's outcome per task under the scenario's objective."""

    config: ReferenceConfig
    """What was computed."""
    reference: str
    """The label the percentages are relative to."""
    per_task: dict[str, dict[str, np.ndarray]]
    """Method -> outcome -> ``[T]`` (``reward``, ``rate_bps``, ``total_energy_j``, ``gain``,
    ``violated_pairs``)."""

    def rows(self) -> list[dict[str, Any]]:
        """One row of means per method."""
        stay = self.per_task["stay"]["reward"]
        best = self.per_task[self.reference]["reward"]
        return [
            {
                "method": method,
                "reward": float(outcome["reward"].mean()),
                "vs_stay": float((outcome["reward"] - stay).mean()),
                "reward_pct": 100.0 * float(outcome["reward"].mean() / best.mean()),
                "rate_bps": float(outcome["rate_bps"].mean()),
                "energy_j": float(outcome["total_energy_j"].mean()),
                "gain": float(outcome["gain"].mean()),
                "violated_pairs": float(outcome["violated_pairs"].mean()),
            }
            for method, outcome in self.per_task.items()
        ]


_OUTCOMES = ("reward", "rate_bps", "total_energy_j", "gain", "violated_pairs")


def compute_reference(
    config: ReferenceConfig, runs: dict[str, str], progress: bool = False
) -> ReferenceResult:
    """Score stay, the baselines, the runs and the references (module docstring).

    Args:
        config: scenario, task set and searches.
        runs: label -> run directory (each trained on ``config.scenario``, the hover error
            aside).
        progress: show the searches' progress bars.

    Raises:
        InputError: a run trained on another scenario.
    """
    scenario = config.scenario
    tasks = study_task_set(scenario, config.tasks, config.task_seed)
    decisions: list[MethodDecisions] = [
        baseline_decisions("stay", "start", scenario, tasks, repeats=1),
        *(baseline_decisions(name, "formation", scenario, tasks, 1) for name in config.baselines),
        *(run_decisions(label, Path(path), scenario, tasks, 1) for label, path in runs.items()),
    ]
    actions = {d.method: d.actions.reshape(config.tasks, -1) for d in decisions}
    nominal = scenario.with_(position_error_std_m=0.0)
    found = global_search(BatchObjective(tasks, nominal), config.global_search, progress)
    actions[GLOBAL] = decision_array(found)
    objective = BatchObjective(tasks, scenario)
    reference = GLOBAL
    if scenario.position_error_std_m > 0:
        point = (scenario.position_error_std_m, scenario.position_sync)
        (actions[ROBUST],) = robust_references(
            tasks, scenario, [point], actions[GLOBAL], config.robust_search, progress=progress
        )
        reference = ROBUST
    index = np.arange(config.tasks)
    per_task = {}
    for method, chosen in actions.items():
        evaluation = objective(chosen, index)
        per_task[method] = {name: getattr(evaluation, name) for name in _OUTCOMES}
    return ReferenceResult(config, reference, per_task)


_COLUMNS = (
    Column("method", "method"),
    Column("reward", "reward", 1.0, ".3f"),
    Column("vs stay", "vs_stay", 1.0, "+.3f"),
    Column("% of reference", "reward_pct", 1.0, ".1f"),
    Column("rate (bit/s)", "rate_bps", 1.0, ".4e"),
    Column("energy (J)", "energy_j", 1.0, ".0f"),
    Column("gain", "gain", 1.0, ".3f"),
    Column("violations", "violated_pairs", 1.0, ".2f"),
)


def format_reference(result: ReferenceResult) -> str:
    """The side-by-side table, headed by the task set and the objective."""
    scenario = result.config.scenario
    error = (
        f"hover error {scenario.position_error_std_m} m ({scenario.position_sync} loop) in "
        "closed-form expectation"
        if scenario.position_error_std_m > 0
        else "no hover error"
    )
    return (
        f"Task set study ({result.config.tasks} tasks from seed {result.config.task_seed}, "
        f"N = {scenario.num_uavs}, {scenario.channel.carrier_frequency_hz:.4g} Hz), deployed "
        f"(C5 safety layer on), {error}; mean per task, % of the {result.reference} reference's "
        "reward:\n" + format_table(result.rows(), _COLUMNS)
    )


def write_reference(result: ReferenceResult, out_dir: Path, force: bool = False) -> list[Path]:
    """``reference.csv``, ``reference_tasks.csv`` and ``reference_config.json`` in ``out_dir``.

    Raises:
        FileExistsError: one of them exists and not ``force`` (nothing is written).
    """
    paths = [out_dir / name for name in _OUTPUTS]
    existing = [str(path) for path in paths if path.exists()]
    if existing and not force:
        raise FileExistsError(
            f"{', '.join(existing)} exist; choose another --out or pass --force to overwrite"
        )
    save_table_csv(result.rows(), paths[0])
    per_task: list[Row] = [
        {"method": method, "task": task, **{k: float(outcome[k][task]) for k in _OUTCOMES}}
        for method, outcome in result.per_task.items()
        for task in range(result.config.tasks)
    ]
    save_table_csv(per_task, paths[1])
    paths[2].write_text(json.dumps(asdict(result.config), indent=2, default=str) + "\n")
    return paths


def check_runs(items: list[str]) -> dict[str, str]:
    """Run directories as ``{label: path}`` (the directory's name as label).

    Raises:
        InputError: an item that is not a directory.
    """
    missing = [item for item in items if not Path(item).is_dir()]
    if missing:
        raise InputError(f"not a run directory: {', '.join(missing)}")
    return {Path(item).name: item for item in items}
