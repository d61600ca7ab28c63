"""The grid of a study: variants x seeds x a training budget, crossed into training cells.

A :class:`Variant` is one configuration (algorithm + dotted overrides, with a legend label); a
:class:`Budget` (``tiny`` / ``quick`` / ``paper``, :data:`BUDGETS`) is what every run of a grid
costs (epochs, tasks, swarm size, network width); :func:`grid_cells` crosses variants, seeds
and a budget into :class:`Cell` s, each an ordinary training run. Overrides that do not change
the resolved config are dropped from a cell's identity, so the same run is shared by every study
that needs it (the default HATRPO-UCB run serves Fig. 5, 7 and 9).

A study declares its grid (:class:`Grid`) from its config; a study config that trains runs
derives from :class:`GridConfig` (the budget and the number of seeds). The sweep runner
(:mod:`uavcb.experiments.sweep`) trains the cells; the study only reads the finished runs.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from uavcb.presets import RUN_BUDGETS
from uavcb.registry import label_of
from uavcb.runs import ConfigError, TrainConfig, build_config, config_to_yaml
from uavcb.validation import check_choice, check_int

__all__ = [
    "BUDGETS",
    "Budget",
    "Cell",
    "Grid",
    "GridConfig",
    "Variant",
    "algorithm_variants",
    "canonical_overrides",
    "cell_name",
    "grid_cells",
]


@dataclass(frozen=True, kw_only=True)
class Variant:
    """One configuration of an experiment's grid (run for every seed)."""

    key: str
    """Identifier within the experiment (rows, CSV ``key`` column)."""
    label: str
    """Legend label."""
    algo: str
    """Registered algorithm name."""
    overrides: tuple[str, ...] = ()
    """Dotted ``key=value`` overrides of the run config (after the preset's)."""

    def __post_init__(self) -> None:
        if not self.key:
            raise ValueError("key must be a non-empty string")
        for item in self.overrides:
            if "=" not in item:
                raise ValueError(f"overrides must look like key=value, got {item!r}")


def algorithm_variants(algos: Sequence[str]) -> tuple[Variant, ...]:
    """One variant per registered algorithm with its registry preset: key the algorithm's name,
    label its display label."""
    return tuple(Variant(key=algo, label=label_of(algo), algo=algo) for algo in algos)


@dataclass(frozen=True, kw_only=True)
class Budget:
    """A training budget shared by every cell of a grid: what one run of a study costs."""

    name: str
    """Budget name (also names the learning studies' sweep: ``reproduce-<name>``)."""
    overrides: tuple[str, ...]
    """Run-config overrides of every cell (budget, swarm size, network width)."""
    algo_overrides: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Extra overrides per algorithm (e.g. MADDPG's replay warm-up at a tiny budget)."""
    seeds: int = 3
    """Default number of seeds (0, 1, ..., seeds - 1)."""
    description: str = ""
    """One line for the CLI help."""


def _budget(name: str, **changes: Any) -> tuple[str, ...]:
    values = {**RUN_BUDGETS[name], **changes}
    return tuple(f"{key}={value}" for key, value in values.items())


BUDGETS: dict[str, Budget] = {
    budget.name: budget
    for budget in (
        Budget(
            name="tiny",
            overrides=(
                "scenario.num_uavs=3",
                "epochs=3",
                "tasks_per_epoch=16",
                "eval_tasks=16",
                "eval_every=1",
                "checkpoint_every=3",
                "learner.hidden_sizes=[8,8]",
            ),
            algo_overrides={
                "maddpg": (
                    "learner.batch_size=16",
                    "learner.warmup_transitions=16",
                    "learner.updates_per_epoch=2",
                )
            },
            seeds=2,
            description="smoke test: N = 3, 3 epochs x 16 tasks, 2 x 8 networks, 2 seeds",
        ),
        Budget(
            name="quick",
            overrides=_budget("quick", epochs=200, eval_every=10),
            seeds=3,
            description="this machine: N = 16, 200 epochs x 200 tasks, 3 seeds",
        ),
        Budget(
            name="paper",
            overrides=_budget("paper"),
            seeds=5,
            description="the paper's budget: N = 16, 2000 epochs x 200 tasks (4e5 episodes), "
            "5 seeds",
        ),
    )
}
"""The training budgets of the studies' grids (a study config's ``budget`` names one)."""


@dataclass(frozen=True, kw_only=True)
class Cell:
    """One training run of a sweep."""

    name: str
    """Run directory name inside the sweep directory."""
    algo: str
    """Registered algorithm name."""
    overrides: tuple[str, ...] = ()
    """Dotted ``key=value`` overrides (preset and variant)."""
    seed: int = 0
    """Run seed."""

    def config(self, sweep_dir: Path) -> TrainConfig:
        """The cell's resolved config, its run directory ``sweep_dir / name``.

        Raises:
            ConfigError: a bad algorithm, key or value (one line).
        """
        return build_config(
            self.algo,
            None,
            [*self.overrides, f"seed={self.seed}", f"name={self.name}", f"runs_dir={sweep_dir}"],
        )


@lru_cache(maxsize=4096)
def _resolved(algo: str, overrides: tuple[str, ...]) -> str:
    return config_to_yaml(build_config(algo, None, list(overrides)))


def canonical_overrides(
    algo: str, base: Sequence[str], overrides: Sequence[str]
) -> tuple[str, ...]:
    """``overrides`` less those that leave the config resolved from ``base`` unchanged.

    Raises:
        ConfigError: a bad key or value in ``base`` or ``overrides``.
    """
    reference = _resolved(algo, tuple(base))
    return tuple(item for item in overrides if _resolved(algo, (*base, item)) != reference)


_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]")


def _slug(override: str) -> str:
    key, value = override.split("=", 1)
    value = value.replace(",", "-").replace(" ", "")
    return _UNSAFE.sub("", f"{key.strip()}={value}")


def cell_name(algo: str, overrides: Sequence[str], seed: int) -> str:
    """``<algo>[+<key>=<value>...]-s<seed>``, safe as a folder name."""
    return algo + "".join(f"+{_slug(item)}" for item in overrides) + f"-s{seed}"


def grid_cells(variants: Sequence[Variant], budget: Budget, seeds: int) -> dict[str, list[Cell]]:
    """Cells of every variant for seeds ``0 .. seeds - 1``: ``{variant key: [cell per seed]}``.

    A variant whose overrides cannot be resolved still gets its cells (named from its raw
    overrides) so that the sweep reports the error per cell.
    """
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds!r}")
    cells: dict[str, list[Cell]] = {}
    for variant in variants:
        base = (*budget.overrides, *budget.algo_overrides.get(variant.algo, ()))
        try:
            own = canonical_overrides(variant.algo, base, variant.overrides)
        except ConfigError:
            own = variant.overrides
        cells[variant.key] = [
            Cell(
                name=cell_name(variant.algo, own, seed),
                algo=variant.algo,
                overrides=(*base, *own),
                seed=seed,
            )
            for seed in range(seeds)
        ]
    return cells


@dataclass(frozen=True, kw_only=True)
class GridConfig:
    """The training side of a study config: a budget and the seeds of every variant."""

    budget: str = "quick"
    """Training budget of every run: a key of :data:`BUDGETS`."""
    seeds: int = 3
    """Seeds 0 .. seeds - 1 of every variant."""

    def __post_init__(self) -> None:
        check_choice(self, "budget", BUDGETS)
        check_int(self, "seeds")

    @property
    def sweep_name(self) -> str:
        """The runs folder of the grid: ``reproduce-<budget>``, shared by every study of this
        budget (a run needed twice is trained once); a study config may override it."""
        return f"reproduce-{self.budget}"


@dataclass(frozen=True)
class Grid:
    """The training runs a study needs: variants x seeds in one sweep folder."""

    sweep: str
    """The sweep folder ``<runs_dir>/<sweep>``."""
    variants: tuple[Variant, ...]
    """The variants, in legend order."""
    cells: Mapping[str, Sequence[Cell]]
    """Variant key -> its cells, one per seed (seed order)."""
    alone: bool = False
    """Each cell trains in a process of its own, whatever ``--batch-runs`` says: a study that
    reads a run's time or memory (a batch's are the batch's, not its runs')."""

    @classmethod
    def of(
        cls,
        variants: Sequence[Variant],
        config: GridConfig,
        sweep: str | None = None,
        *,
        alone: bool = False,
    ) -> Grid:
        """``variants`` x ``config.seeds`` seeds at ``config.budget``, in ``sweep`` (default:
        :attr:`GridConfig.sweep_name`); ``alone``: :attr:`alone`."""
        cells = grid_cells(variants, BUDGETS[config.budget], config.seeds)
        return cls(sweep or config.sweep_name, tuple(variants), cells, alone)

    @classmethod
    def empty(cls) -> Grid:
        """No training runs (a study that trains nothing)."""
        return cls("", (), {})

    @property
    def all_cells(self) -> tuple[Cell, ...]:
        """Every cell, variant by variant."""
        return tuple(cell for cells in self.cells.values() for cell in cells)

    @property
    def labels(self) -> dict[str, str]:
        """Variant key -> legend label."""
        return {variant.key: variant.label for variant in self.variants}
