"""One writer per run directory: an exclusive lock held while a run trains.

Whoever writes a run directory — ``uavcb train`` (fresh, ``--resume``, ``--force``) or a sweep's
cell — holds :func:`run_lock` on it first, for the whole training: a second writer stops with
:class:`RunBusy` (one line naming the directory and the holder) before it reads, replaces or
deletes anything, and a sweep reports the cell busy and waits for it.

The lock is a POSIX ``flock`` on ``<runs_dir>/.locks/<run name>``, a sibling of the run directory
(:func:`lock_file`): the run directory itself holds only the run, so ``--force`` deleting it and
everything that reads or scans it are untouched by the lock, and a sweep's cells lock the same
files as before (``<sweep_dir>/.locks/<cell name>``). The kernel releases the lock when its
holder exits, however it dies (``kill -9`` included), so a stale lock never blocks a run; the
file stays, and holds the holder's pid, host and start time (JSON) while it is held, nothing
once released. Readers take no lock: the run store writes every file a reader loads through a
temporary file and a rename (:mod:`uavcb.runs.store`).
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

__all__ = ["Holder", "RunBusy", "RunLock", "lock_file", "run_lock"]

LOCKS = ".locks"
"""Folder of the lock files, beside the run directories (in the runs folder or a sweep's)."""


@dataclass(frozen=True, kw_only=True)
class Holder:
    """The process that holds a run directory's lock (the lock file's contents)."""

    pid: int
    """Its process id (on ``host``)."""
    host: str
    """Its host name."""
    started: str
    """When it took the lock (ISO 8601, UTC, seconds)."""

    def __str__(self) -> str:
        return f"pid {self.pid} on {self.host}, since {self.started}"


class RunBusy(OSError):
    """Another process holds the run directory's lock (an output that cannot be written now)."""

    def __init__(self, run_dir: Path, holder: Holder | None) -> None:
        who = str(holder) if holder is not None else "holder not known yet"
        super().__init__(
            f"run directory {run_dir} is being written by another process ({who}); "
            "wait for it to end or stop it"
        )
        self.run_dir = run_dir
        """The busy run directory."""
        self.holder = holder
        """The process that holds it, when its lock file says (``None``: not written yet)."""


@dataclass(frozen=True)
class RunLock:
    """A held lock of a run directory (what :func:`run_lock` yields)."""

    run_dir: Path
    """The locked run directory."""
    path: Path
    """Its lock file (:func:`lock_file`), absolute."""
    holder: Holder
    """This process, as the lock file records it."""


def lock_file(run_dir: Path) -> Path:
    """The lock file of ``run_dir``: ``<parent>/.locks/<name>``, absolute."""
    run_dir = Path(os.path.abspath(run_dir))
    return run_dir.parent / LOCKS / run_dir.name


def _holder(fd: int) -> Holder | None:
    """The holder recorded in an open lock file; ``None`` if empty or unreadable."""
    try:
        record = json.loads(os.pread(fd, 4096, 0))
        return Holder(pid=int(record["pid"]), host=str(record["host"]), started=record["started"])
    except (ValueError, TypeError, KeyError):
        return None


@contextmanager
def run_lock(run_dir: Path, *, wait: bool = False) -> Iterator[RunLock]:
    """Hold the exclusive lock of ``run_dir`` (module docstring) for the ``with`` block.

    Locks are per open file, not per process: a caller that holds the lock and calls
    :func:`~uavcb.runs.loop.train` passes it on (``train(..., lock=...)``) instead of locking
    again, which would find the directory busy.

    Args:
        run_dir: the run directory (need not exist; its parent's ``.locks/`` is created).
        wait: block until the lock is free instead of raising :class:`RunBusy`.

    Raises:
        RunBusy: another process holds it (and not ``wait``).
    """
    path = lock_file(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # no O_TRUNC: it may name the holder
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise RunBusy(Path(run_dir), _holder(fd)) from None
        holder = Holder(
            pid=os.getpid(),
            host=socket.gethostname(),
            started=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(asdict(holder)) + "\n").encode(), 0)
        try:
            yield RunLock(Path(run_dir), path, holder)
        finally:
            os.ftruncate(fd, 0)  # released: no holder to name
    finally:
        os.close(fd)  # releases the lock
