"""Preset names and budgets, as plain data (importing this module loads nothing heavy, so the
command line can offer them in ``--help``)."""

from __future__ import annotations

from typing import Any

__all__ = ["RUN_BUDGETS", "STUDY_PRESETS"]

RUN_BUDGETS: dict[str, dict[str, Any]] = {
    "quick": {"epochs": 200, "tasks_per_epoch": 200, "eval_every": 10, "checkpoint_every": 50},
    "paper": {"epochs": 2000, "tasks_per_epoch": 200, "eval_every": 20, "checkpoint_every": 100},
}
"""Training budgets: ``quick`` (4e4 episodes, minutes on one core) and ``paper`` (4e5 episodes,
the paper's 2000 x 200). ``uavcb train --preset`` and the studies' presets of the same name use
the same budget."""

STUDY_PRESETS: tuple[str, ...] = ("tiny", "quick", "paper")
"""The presets every study has, smallest first: ``tiny`` (the test suite, seconds), ``quick``
(this machine) and ``paper`` (the paper's budget)."""
