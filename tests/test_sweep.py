"""Sweeps (``uavcb.experiments.sweep``): skip finished cells, resume interrupted ones, report
failures, and run cells on worker processes, Ray and submitit.

Cells are tiny runs (N = 3, 3-4 epochs of 16 tasks, 8-unit networks): a fraction of a second
each in this process; the subprocess backends add their start-up (torch import) on top.
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from uavcb.algos.hatrpo import HATRPO
from uavcb.cli import main
from uavcb.experiments.grid import BUDGETS, Cell, Variant, grid_cells
from uavcb.experiments.sweep import (
    BACKENDS,
    Execution,
    Sweep,
    SweepFailed,
    cell_status,
    plan_sweep,
    run_cell,
    run_sweep,
    run_sweeps,
)
from uavcb.runs.lock import run_lock
from uavcb.studies.hyperparameters import VARIANTS as HYPERPARAMETER_VARIANTS

TINY = BUDGETS["tiny"].overrides


class _Interrupted(Exception):
    """Stands for a crash in the middle of a run."""


def _cells(*specs: tuple[str, int], extra: tuple[str, ...] = ()) -> tuple[Cell, ...]:
    return tuple(
        Cell(name=f"{algo}-s{seed}", algo=algo, overrides=(*TINY, *extra), seed=seed)
        for algo, seed in specs
    )


def _mtimes(sweep_dir: Path) -> dict[str, float]:
    return {path.parent.name: path.stat().st_mtime_ns for path in sweep_dir.glob("*/metrics.csv")}


def _finished(run_dir: str | Path) -> bool:
    path = Path(run_dir) / "summary.json"
    return path.is_file() and "finished" in json.loads(path.read_text())


def test_serial_sweep_trains_every_cell_then_skips_them(tmp_path: Path) -> None:
    sweep = Sweep("s", _cells(("ippo", 0), ("ippo", 1), ("hatrpo-ucb", 0)))
    first = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False)
    assert [r.outcome for r in first.results] == ["trained"] * 3
    assert all(_finished(r.run_dir) for r in first.results)
    assert all(r.pid == os.getpid() for r in first.results)
    before = _mtimes(tmp_path / "s")

    second = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False)
    assert [r.outcome for r in second.results] == ["skipped"] * 3
    assert _mtimes(tmp_path / "s") == before  # nothing was written again


def test_interrupted_cell_resumes_and_finished_cells_are_skipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Checkpoints every 2 epochs of 4; the HATRPO-UCB cell crashes in its third update.
    extra = ("epochs=4", "checkpoint_every=2")
    sweep = Sweep("s", _cells(("ippo", 0), ("hatrpo-ucb", 0), extra=extra))
    original = HATRPO.update_runs
    calls = {"n": 0}

    def crashing_update(self: HATRPO, rollout: object) -> list[dict[str, float]]:
        calls["n"] += 1
        if calls["n"] == 3:
            raise _Interrupted("power cut")
        return original(self, rollout)  # type: ignore[arg-type]

    monkeypatch.setattr(HATRPO, "update_runs", crashing_update)
    first = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False).by_name()
    assert first["ippo-s0"].outcome == "trained"
    assert first["hatrpo-ucb-s0"].outcome == "failed"
    assert first["hatrpo-ucb-s0"].error == "_Interrupted: power cut"
    interrupted = tmp_path / "s" / "hatrpo-ucb-s0"
    assert (interrupted / "checkpoints" / "latest.pt").is_file()
    assert not (interrupted / "summary.json").exists()
    assert cell_status(sweep.cells[1].config(tmp_path / "s")) == "resume"
    ippo_mtime = _mtimes(tmp_path / "s")["ippo-s0"]

    monkeypatch.setattr(HATRPO, "update_runs", original)
    second = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False).by_name()
    assert second["ippo-s0"].outcome == "skipped"
    assert second["hatrpo-ucb-s0"].outcome == "resumed"
    assert _finished(interrupted)
    epochs = [line.split(",")[0] for line in (interrupted / "metrics.csv").read_text().split()]
    assert epochs == ["epoch", "0", "1", "2", "3"]  # epochs 0-1 kept, 2-3 trained on resume
    assert _mtimes(tmp_path / "s")["ippo-s0"] == ippo_mtime


def test_changed_config_retrains_the_cell(tmp_path: Path) -> None:
    (cell,) = _cells(("ippo", 0))
    run_sweep(Sweep("s", (cell,)), tmp_path, Execution(backend="serial"), progress=False)
    changed = Cell(name=cell.name, algo="ippo", overrides=(*TINY, "eval_tasks=8"), seed=0)
    assert cell_status(changed.config(tmp_path / "s")) == "restart"
    report = run_sweep(
        Sweep("s", (changed,)), tmp_path, Execution(backend="serial"), progress=False
    )
    assert report.results[0].outcome == "trained"
    assert cell_status(changed.config(tmp_path / "s")) == "finished"


def test_a_failing_cell_is_reported_and_the_others_complete(tmp_path: Path) -> None:
    bad = Cell(name="bad", algo="ippo", overrides=(*TINY, "learner.no_such_field=1"))
    sweep = Sweep("s", (bad, *_cells(("ippo", 0))))
    report = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False)
    results = report.by_name()
    assert results["bad"].outcome == "failed"
    assert "no_such_field" in results["bad"].error and "\n" not in results["bad"].error
    assert results["ippo-s0"].outcome == "trained" and _finished(results["ippo-s0"].run_dir)
    with pytest.raises(SweepFailed, match=r"1 of 2 cells failed: bad: .*no_such_field"):
        report.raise_for_failures()


def test_a_cell_locked_by_another_sweep_is_not_trained_twice(tmp_path: Path) -> None:
    (cell,) = _cells(("ippo", 0))
    with run_lock(tmp_path / "s" / cell.name) as lock:
        busy = run_cell(cell, str(tmp_path / "s"))
    assert busy.outcome == "failed"
    assert busy.error == (
        f"RunBusy: run directory {tmp_path / 's' / cell.name} is being written by another "
        f"process ({lock.holder}); wait for it to end or stop it"
    )
    assert busy.busy  # the sweep waits for such a cell instead of failing it
    assert not (tmp_path / "s" / cell.name).exists()
    assert run_cell(cell, str(tmp_path / "s")).outcome == "trained"  # the lock is released


def test_a_sweep_waits_for_a_busy_cell_after_its_other_cells(tmp_path: Path) -> None:
    """A cell another sweep holds is left for last and waited for, not reported failed."""
    busy_cell, free_cell = _cells(("ippo", 0), ("ippo", 1))
    locked = threading.Event()
    released_at: list[float] = []

    def other_sweep() -> None:  # holds the busy cell until this sweep has trained the free one
        with run_lock(tmp_path / "s" / busy_cell.name):
            locked.set()
            free_summary = tmp_path / "s" / free_cell.name / "summary.json"
            deadline = time.time() + 120
            while not _finished(free_summary.parent) and time.time() < deadline:
                time.sleep(0.05)
            released_at.append(time.time())

    holder = threading.Thread(target=other_sweep)
    holder.start()
    assert locked.wait(timeout=10)
    sweep = Sweep("s", (busy_cell, free_cell))
    report = run_sweep(sweep, tmp_path, Execution(backend="serial"), progress=False)
    holder.join()
    assert [result.outcome for result in report.results] == ["trained", "trained"]
    assert _finished(tmp_path / "s" / busy_cell.name)
    summary = tmp_path / "s" / busy_cell.name / "summary.json"
    assert summary.stat().st_mtime >= released_at[0]  # trained only once the lock was free


def test_local_backend_runs_cells_in_worker_processes(tmp_path: Path) -> None:
    bad = Cell(name="bad", algo="no-such-algo")
    sweep = Sweep("s", (*_cells(("ippo", 0), ("ippo", 1)), bad))
    report = run_sweep(sweep, tmp_path, Execution(backend="local", workers=2), progress=False)
    results = report.by_name()
    assert results["bad"].outcome == "failed" and "no-such-algo" in results["bad"].error
    for name in ("ippo-s0", "ippo-s1"):
        assert results[name].outcome == "trained" and _finished(results[name].run_dir)
        assert results[name].pid not in (0, os.getpid())


def test_ray_backend_on_a_local_instance(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    sweep = Sweep("s", _cells(("ippo", 0), ("ippo", 1)))
    report = run_sweep(sweep, tmp_path, Execution(backend="ray", workers=2), progress=False)
    assert [r.outcome for r in report.results] == ["trained"] * 2
    assert all(_finished(r.run_dir) and r.pid != os.getpid() for r in report.results)


def test_slurm_backend_with_the_submitit_local_executor(tmp_path: Path) -> None:
    pytest.importorskip("submitit")
    sweep = Sweep("s", _cells(("ippo", 0), ("ippo", 1)))
    execution = Execution(backend="slurm", cluster="local", timeout_min=5, poll_s=0.2)
    report = run_sweep(sweep, tmp_path, execution, progress=False)
    assert [r.outcome for r in report.results] == ["trained"] * 2
    assert all(_finished(r.run_dir) and r.pid != os.getpid() for r in report.results)
    assert any((tmp_path / ".submitit").rglob("*_log.out"))  # beside the sweeps


def test_grid_shares_runs_whose_overrides_change_nothing() -> None:
    base = Variant(key="base", label="HATRPO-UCB", algo="hatrpo-ucb")
    adam = next(v for v in HYPERPARAMETER_VARIANTS if v.key == "critic_optimizer=adam")
    sgd = next(v for v in HYPERPARAMETER_VARIANTS if v.key == "critic_optimizer=sgd")
    wide = next(v for v in HYPERPARAMETER_VARIANTS if v.key == "hidden_sizes=[64,64]")
    quick = grid_cells((base, adam, sgd, wide), BUDGETS["quick"], seeds=2)
    assert quick[adam.key] == quick["base"]  # Adam is the default: the same cells
    assert quick[wide.key] == quick["base"]  # so is 2 x 64 at the quick preset
    assert [c.name for c in quick[sgd.key]] == [
        "hatrpo-ucb+learner.critic_optimizer=sgd-s0",
        "hatrpo-ucb+learner.critic_optimizer=sgd-s1",
    ]
    tiny = grid_cells((base, wide), BUDGETS["tiny"], seeds=1)
    assert tiny[wide.key][0].name == "hatrpo-ucb+learner.hidden_sizes=64-64-s0"  # tiny is 2 x 8


def test_sweep_rejects_two_different_cells_of_one_name() -> None:
    with pytest.raises(ValueError, match="two different cells are named 'x'"):
        Sweep("s", (Cell(name="x", algo="ippo"), Cell(name="x", algo="mappo")))
    with pytest.raises(ValueError, match="backend must be one of"):
        Execution(backend="mpi")


def test_a_plan_names_the_finished_cells_and_the_processes_without_training(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``plan_sweep`` / ``uavcb reproduce --plan``: the finished cells, the batches of the others
    and the epoch each starts from (its checkpoint's), and nothing written."""
    sweep = Sweep("s", _cells(("hatrpo-ucb", 0), ("hatrpo-ucb", 1), ("hatrpo-ucb", 2), ("ippo", 0)))
    execution = Execution(backend="serial", batch_runs=2)
    fresh = plan_sweep(sweep, tmp_path, execution)
    assert fresh.finished == () and fresh.failed == ()
    assert [job.cells for job in fresh.jobs] == [
        ("hatrpo-ucb-s0", "hatrpo-ucb-s1"),
        ("hatrpo-ucb-s2",),
        ("ippo-s0",),
    ]
    assert [job.start_epochs for job in fresh.jobs] == [(0, 0), (0,), (0,)]
    assert [job.run_epochs for job in fresh.jobs] == [6, 3, 3]  # the tiny budget: 3 epochs
    assert not tmp_path.joinpath("s").exists()
    run_sweep(Sweep("s", sweep.cells[:2]), tmp_path, execution, progress=False)
    (tmp_path / "s" / "hatrpo-ucb-s1" / "summary.json").unlink()  # killed after its checkpoint
    later = plan_sweep(sweep, tmp_path, execution)
    assert later.finished == ("hatrpo-ucb-s0",)
    assert [(job.cells, job.start_epochs) for job in later.jobs] == [
        (("hatrpo-ucb-s1", "hatrpo-ucb-s2"), (3, 0)),
        (("ippo-s0",), (0,)),
    ]
    listing = sorted(path.name for path in (tmp_path / "s").iterdir())
    runs = tmp_path / "runs"
    assert (
        main(["reproduce", "convergence", "--preset", "tiny", "--plan", "--runs-dir", str(runs)])
        == 0
    )
    printed = capsys.readouterr().out
    assert "0 cells finished, 0 failing, 12 to train in 12 processes, up to 1 run each" in printed
    assert "run-epochs left: " in printed
    # the scaling study reads a run's time and memory: its cells train alone, batched or not
    argv = ["reproduce", "scaling", "--preset", "tiny", "--plan", "--runs-dir", str(runs)]
    assert main([*argv, "--batch-runs", "4"]) == 0
    assert "4 to train in 4 processes, up to 1 run each" in capsys.readouterr().out
    assert not runs.exists()
    assert sorted(path.name for path in (tmp_path / "s").iterdir()) == listing


def test_the_sweeps_of_one_command_share_one_pool(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``run_sweeps``: every sweep's jobs go to the backend at once (a worker never idles
    while another sweep has work), each sweep batched by its own ``batch_runs``."""
    calls: list[list[tuple[str, int]]] = []
    serial = BACKENDS["serial"]

    def recorded(jobs, execution, report) -> None:
        calls.append([(job.sweep_dir.name, len(job.cells)) for job in jobs])
        serial(jobs, execution, report)

    monkeypatch.setitem(BACKENDS, "serial", recorded)
    alone = Sweep("a", _cells(("hatrpo-ucb", 0), ("hatrpo-ucb", 1)))
    batched = Sweep("b", _cells(("hatrpo-ucb", 0), ("hatrpo-ucb", 1)))
    serial_execution = Execution(backend="serial")
    reports = run_sweeps(
        [(alone, serial_execution), (batched, replace(serial_execution, batch_runs=2))],
        tmp_path,
        progress=False,
    )
    assert calls == [[("a", 1), ("a", 1), ("b", 2)]]
    for name, report in reports.items():
        assert report.sweep_dir == tmp_path / name
        assert [r.outcome for r in report.results] == ["trained", "trained"]
        assert all(_finished(r.run_dir) for r in report.results)
    with pytest.raises(ValueError, match="differ in batch_runs only"):
        run_sweeps([(alone, serial_execution), (batched, Execution(backend="local"))], tmp_path)
