"""One writer per run directory (``uavcb.runs.lock``): a second ``uavcb train`` (fresh,
``--resume``, ``--force``) of a run another process is writing refuses in one line naming the
holder and touches nothing; a killed holder frees the lock; a sweep waits for a cell that a
hand-started ``uavcb train`` is writing, and a hand-started ``--force`` refuses a cell a sweep is
training; the files readers load are written through a temporary file and a rename.

The other writer is a separate process (``subprocess``) except where a sweep in this process
holds the lock (a ``flock`` is per open file, so a second thread conflicts as a second process).
Runs are tiny (N = 3, 16 tasks, 2 x 8 networks).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from test_cli_train import TINY, Outcome, _run  # the tiny run (epochs= given after TINY wins)
from test_cli_train import _train_argv as tiny_train_argv

import uavcb
from uavcb.experiments.grid import Cell
from uavcb.experiments.sweep import Execution, Sweep, run_cell, run_sweep
from uavcb.runs import build_config, train
from uavcb.runs.lock import Holder, RunBusy, lock_file, run_lock
from uavcb.runs.store import write_summary

HOLD = """
import sys
from pathlib import Path
from uavcb.runs.lock import run_lock
with run_lock(Path(sys.argv[1])):
    print("locked", flush=True)
    sys.stdin.readline()
"""
"""A process that holds a run directory's lock until its stdin closes."""
CLI = "from uavcb.cli import main; raise SystemExit(main())"


def _train_argv(runs_dir: Path, *extra: str, name: str = "x") -> list[str]:
    """``uavcb train`` of a tiny HATRPO-UCB run, without the evaluation; ``extra`` (flags and
    overrides) last, so that its ``epochs=`` wins."""
    return [*tiny_train_argv(runs_dir, "--no-evaluation", name=name), *extra]


def _spawn(*args: str) -> subprocess.Popen[str]:
    """``python args`` with this checkout of uavcb first on the path."""
    env = {
        **os.environ,
        "PYTHONPATH": str(Path(uavcb.__file__).parents[1]),
        "UAVCB_NUM_THREADS": "1",
    }
    return subprocess.Popen(
        [sys.executable, *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _wait_for_holder(
    run_dir: Path, pid: int, process: subprocess.Popen[str] | None = None, timeout_s: float = 120
) -> None:
    """Until process ``pid`` holds the lock of ``run_dir`` (its lock file names it); fails if
    ``process`` ends first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process is None or process.poll() is None, process.communicate()
        with contextlib.suppress(OSError, ValueError):
            if json.loads(lock_file(run_dir).read_text())["pid"] == pid:
                return
        time.sleep(0.01)
    raise AssertionError(f"{pid} did not lock {run_dir}")


def _snapshot(run_dir: Path) -> dict[str, str]:
    """Every file of a run directory -> digest of its bytes."""
    return {
        str(path.relative_to(run_dir)): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(run_dir.rglob("*"))
        if path.is_file()
    }


def _epochs(run_dir: Path) -> list[int]:
    return [int(line.split(",")[0]) for line in (run_dir / "metrics.csv").read_text().split()[1:]]


def _assert_refused(outcome: Outcome, run_dir: Path, pid: int) -> None:
    """Exit 1 and one line naming the directory and the holder (pid, host, start time)."""
    assert outcome.code == 1, outcome
    lines = outcome.err.strip().splitlines()
    assert len(lines) == 1, outcome.err
    assert lines[0].startswith(f"uavcb: error: run directory {run_dir} is being written"), lines
    assert f"(pid {pid} on {socket.gethostname()}, since 20" in lines[0], lines


@pytest.fixture(scope="module")
def held_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, int]]:
    """A finished tiny run whose lock another process holds: (run directory, holder's pid)."""
    runs_dir = tmp_path_factory.mktemp("held")
    assert _run(_train_argv(runs_dir, "epochs=2")).code == 0
    holder = _spawn("-c", HOLD, str(runs_dir / "x"))
    assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
    yield runs_dir / "x", holder.pid
    holder.communicate(timeout=60)  # closes its stdin: it releases and exits
    assert holder.returncode == 0


@pytest.mark.parametrize("flags", [[], ["--resume"], ["--force"]], ids=["fresh", "resume", "force"])
def test_a_second_writer_of_a_held_run_refuses_and_touches_nothing(
    held_run: tuple[Path, int], flags: list[str]
) -> None:
    run_dir, pid = held_run
    before = _snapshot(run_dir)
    _assert_refused(_run(_train_argv(run_dir.parent, *flags, "epochs=3")), run_dir, pid)
    assert _snapshot(run_dir) == before  # --force deleted nothing


def test_a_killed_trainer_frees_the_lock_and_its_run_resumes(tmp_path: Path) -> None:
    """A ``uavcb train`` process holds its run while it trains (``--resume`` refuses, naming
    it); after ``kill -9`` the lock is free and ``--resume`` finishes the run."""
    run_dir = tmp_path / "x"
    trainer = _spawn("-c", CLI, *_train_argv(tmp_path, "epochs=100000", "checkpoint_every=1"))
    try:
        _wait_for_holder(run_dir, trainer.pid, trainer)
        while not (run_dir / "checkpoints" / "latest.pt").exists():
            assert trainer.poll() is None, trainer.communicate()
            time.sleep(0.02)
        _assert_refused(_run(_train_argv(tmp_path, "--resume")), run_dir, trainer.pid)
    finally:
        trainer.send_signal(signal.SIGKILL)
        trainer.communicate(timeout=60)
    assert trainer.returncode == -signal.SIGKILL
    epoch = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=False)["epoch"]
    outcome = _run(_train_argv(tmp_path, "--resume", f"epochs={epoch + 2}"))
    assert outcome.code == 0, outcome.err
    assert _epochs(run_dir) == list(range(epoch + 2))
    assert "finished" in json.loads((run_dir / "summary.json").read_text())
    assert lock_file(run_dir).read_text() == ""  # released: no holder named


def test_a_sweep_waits_for_a_cell_that_a_hand_started_train_is_writing(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The sweep reports the cell busy (naming the process), and its second pass waits for
    the hand-started run, then skips it: finished, with the cell's config."""
    cell = Cell(name="hand", algo="hatrpo-ucb", overrides=(*TINY, "epochs=10"))
    sweep_dir = tmp_path / "s"
    by_hand = _spawn("-c", CLI, *_train_argv(sweep_dir, "epochs=10", "seed=0", name=cell.name))
    _wait_for_holder(sweep_dir / cell.name, by_hand.pid, by_hand)
    busy = run_cell(cell, str(sweep_dir))
    assert busy.busy and busy.outcome == "failed"
    assert f"is being written by another process (pid {by_hand.pid} on " in busy.error
    with caplog.at_level("INFO", logger="uavcb.experiments.sweep"):
        report = run_sweep(
            Sweep("s", (cell,)), tmp_path, Execution(backend="serial"), progress=False
        )
    assert f"pid {by_hand.pid}" in caplog.text
    _, err = by_hand.communicate(timeout=120)
    assert by_hand.returncode == 0, err
    assert report.results[0].outcome == "skipped"
    assert _epochs(sweep_dir / cell.name) == list(range(10))


def test_force_on_a_cell_a_sweep_is_training_refuses_and_the_cell_finishes(
    tmp_path: Path,
) -> None:
    """Issue 25's case 2 against a sweep: the hand-started ``--force`` deletes nothing."""
    cell = Cell(name="swept", algo="hatrpo-ucb", overrides=(*TINY, "epochs=20"))
    sweep_dir = tmp_path / "s"
    results = []
    sweeping = threading.Thread(target=lambda: results.append(run_cell(cell, str(sweep_dir))))
    sweeping.start()
    try:
        _wait_for_holder(sweep_dir / cell.name, os.getpid())
        forced = _run(_train_argv(sweep_dir, "--force", "epochs=3", name=cell.name))
    finally:
        sweeping.join()
    _assert_refused(forced, sweep_dir / cell.name, os.getpid())
    assert results[0].outcome == "trained", results[0].error
    assert _epochs(sweep_dir / cell.name) == list(range(20))


def test_the_lock_file_names_its_holder_while_held(tmp_path: Path) -> None:
    run_dir = tmp_path / "runs" / "x"
    with run_lock(run_dir) as lock:
        assert lock.path == tmp_path / "runs" / ".locks" / "x"  # beside the run, not in it
        assert not run_dir.exists()
        assert Holder(**json.loads(lock.path.read_text())) == lock.holder
        assert lock.holder.pid == os.getpid() and lock.holder.host == socket.gethostname()
        with pytest.raises(RunBusy) as raised, run_lock(run_dir):
            pass
        assert raised.value.holder == lock.holder and raised.value.run_dir == run_dir
        assert "\n" not in str(raised.value)
    assert lock.path.read_text() == ""
    with run_lock(run_dir):  # released
        pass


def test_a_waiting_lock_blocks_until_the_holder_releases(tmp_path: Path) -> None:
    taken_at: list[float] = []

    def waiter() -> None:
        with run_lock(tmp_path / "x", wait=True):
            taken_at.append(time.monotonic())

    with run_lock(tmp_path / "x"):
        thread = threading.Thread(target=waiter)
        thread.start()
        time.sleep(0.2)
        assert not taken_at
        released_at = time.monotonic()
    thread.join(timeout=30)
    assert taken_at and taken_at[0] >= released_at


def test_train_refuses_the_lock_of_another_directory(tmp_path: Path) -> None:
    config = build_config("hatrpo-ucb", None, [*TINY, f"runs_dir={tmp_path}", "name=b"])
    with run_lock(tmp_path / "a") as lock, pytest.raises(ValueError, match="not of"):
        train(config, progress=False, lock=lock)
    assert not config.run_dir.exists()


def test_run_files_are_written_through_a_temporary_file_and_a_rename(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """config.yaml, meta.json, summary.json, the checkpoint and a resumed run's metrics.csv:
    each is written in full to ``<file>.tmp`` beside it, then renamed over it."""
    replaced: list[tuple[Path, Path]] = []
    real_replace = os.replace

    def recording_replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        replaced.append((Path(src), Path(dst)))
        real_replace(src, dst)

    monkeypatch.setattr("uavcb.runs.store.os.replace", recording_replace)
    config = build_config("hatrpo-ucb", None, [*TINY, "epochs=2", f"runs_dir={tmp_path}"])
    train(config, progress=False)
    longer = build_config("hatrpo-ucb", None, [*TINY, "epochs=3", f"runs_dir={tmp_path}"])
    train(longer, resume=True, progress=False)  # a budget change: config.yaml rewritten
    run_dir = config.run_dir
    names = {str(dst.relative_to(run_dir)) for _, dst in replaced}
    assert {"config.yaml", "meta.json", "summary.json", "metrics.csv"} <= names
    assert "checkpoints/latest.pt" in names
    for src, dst in replaced:
        assert src == dst.with_name(dst.name + ".tmp")
    assert not list(run_dir.rglob("*.tmp"))


def test_a_reader_sees_the_old_summary_or_the_new_never_part_of_one(tmp_path: Path) -> None:
    versions = [[float(i)] * 5_000 for i in range(2)]
    write_summary(tmp_path, {"value": versions[0]})
    stop = threading.Event()

    def writer() -> None:
        for i in range(10_000):
            if stop.is_set():
                return
            write_summary(tmp_path, {"value": versions[i % 2]})

    thread = threading.Thread(target=writer)
    thread.start()
    try:
        for _ in range(200):
            assert json.loads((tmp_path / "summary.json").read_text())["value"] in versions
    finally:
        stop.set()
        thread.join()
