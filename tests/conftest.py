"""Shared pytest configuration: one intra-op thread per process, devices and seeded generators."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest
import torch

if TYPE_CHECKING:
    from uavcb.experiments.study import StudyContext

DEVICES = ["cpu", *(["cuda"] if torch.cuda.is_available() else [])]


def pytest_configure(config: pytest.Config) -> None:
    # One thread per process is the project default on the 2-core machine (docs/design.md).
    torch.set_num_threads(1)


@pytest.fixture(params=DEVICES)
def device(request: pytest.FixtureRequest) -> torch.device:
    """Every available torch device: CPU always, CUDA when present."""
    return torch.device(request.param)


@pytest.fixture
def generator() -> torch.Generator:
    """A CPU generator with a fixed seed, fresh for every test."""
    return torch.Generator().manual_seed(20240607)


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained HATRPO-UCB run (3 UAVs, 2 epochs), shared by the studies that take a
    trained policy's formation or decisions (phase errors, patterns, optimality gap)."""
    from uavcb.runs import build_config, train

    overrides = ["epochs=2", "tasks_per_epoch=16", "eval_tasks=16", "scenario.num_uavs=3"]
    runs = tmp_path_factory.mktemp("tiny_runs")
    config = build_config("hatrpo-ucb", None, [*overrides, f"runs_dir={runs}", "name=tiny"])
    return train(config, progress=False)


@pytest.fixture(scope="session")
def tiny_context(tmp_path_factory: pytest.TempPathFactory) -> StudyContext:
    """The context of the tiny studies of the whole session: serial sweeps into one runs root,
    so a tiny training run that several studies share (the learning studies') is trained once
    and skipped by every later sweep."""
    from uavcb.experiments.study import StudyContext
    from uavcb.experiments.sweep import Execution

    return StudyContext(
        runs_dir=tmp_path_factory.mktemp("study_runs"),
        execution=Execution(backend="serial"),
        progress=False,
    )
