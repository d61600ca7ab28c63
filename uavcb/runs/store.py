"""The run directory: provenance, checkpoints, the metrics writer and memory statistics.

A run lives in ``runs/<name>/``:

* ``config.yaml`` — the resolved :class:`~uavcb.runs.config.TrainConfig`;
* ``meta.json`` — seed, package version, git commit, command line, start time;
* ``metrics.csv`` — one row per epoch (``train/*``, ``losses/*``, ``timers/*``, ``eval/*``);
* ``tb/`` — the same scalars as TensorBoard events;
* ``checkpoints/latest.pt`` (and ``epoch_<k>.pt``) — everything needed to resume exactly;
* ``summary.json`` — initial and final evaluation, wall time, peak memory, when it finished.

An existing run directory is never overwritten without ``force``, and only by the process that
holds its lock (:mod:`uavcb.runs.lock`; ``train`` takes it). Every file a reader loads
(``config.yaml``, ``meta.json``, ``summary.json``, the checkpoints, ``metrics.csv`` when a resumed
run rewrites it) is written to ``<file>.tmp`` in the same directory and renamed over the file
(``os.replace``), so a reader, which takes no lock, sees the old file or the new one, never part of
one, also while the run trains. ``metrics.csv`` otherwise grows by appended rows (a reader
during training may see the last row incomplete).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import resource
import shutil
import subprocess
import sys
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch

import uavcb
from uavcb.runs.config import TrainConfig, config_to_yaml
from uavcb.validation import InputError

__all__ = [
    "CHECKPOINT",
    "MetricsWriter",
    "load_checkpoint",
    "memory_usage",
    "peak_rss_mib",
    "has_checkpoint",
    "checkpoint_epoch",
    "create_run_dir",
    "save_checkpoint",
    "write_config",
    "write_summary",
]

logger = logging.getLogger(__name__)

CHECKPOINT = "latest.pt"
"""File name of the checkpoint a run resumes from (in ``<run>/checkpoints/``)."""


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def has_checkpoint(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint to resume from."""
    return (run_dir / "checkpoints" / CHECKPOINT).is_file()


def checkpoint_epoch(run_dir: Path) -> int:
    """The epoch ``run_dir``'s checkpoint resumes from (0 without one).

    Raises:
        InputError: a corrupt checkpoint.
    """
    if not has_checkpoint(run_dir):
        return 0
    return int(load_checkpoint(run_dir / "checkpoints" / CHECKPOINT)["epoch"])


def create_run_dir(config: TrainConfig, force: bool) -> Path:
    """The run directory of ``config``, created with its config and provenance; an existing,
    non-empty one is replaced only with ``force``.

    Raises:
        FileExistsError: the directory holds a run and not ``force``.
    """
    run_dir = config.run_dir
    if run_dir.exists() and any(run_dir.iterdir()):
        if not force:
            raise FileExistsError(
                f"run directory {run_dir} exists; use --resume to continue it or --force to "
                "overwrite it"
            )
        logger.info("replacing the run in %s (force)", run_dir)
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "checkpoints").mkdir()
    write_config(run_dir, config)
    meta = {
        "seed": config.seed,
        "algo": config.algo,
        "version": uavcb.__version__,
        "git_commit": _git_commit(),
        "command": " ".join(sys.argv),
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "torch": torch.__version__,
    }
    _write_text(run_dir / "meta.json", json.dumps(meta, indent=2) + "\n")
    return run_dir


def _replace(path: Path, write: Callable[[Path], object]) -> None:
    """Write ``path`` atomically: ``write`` fills ``<path>.tmp``, which is renamed over
    ``path``. The name is fixed: a run directory has one writer."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def _write_text(path: Path, text: str) -> None:
    _replace(path, lambda tmp: tmp.write_text(text))


def write_config(run_dir: Path, config: TrainConfig) -> None:
    """``config.yaml``: the resolved config (rewritten when a resumed run changes its budget)."""
    _write_text(run_dir / "config.yaml", config_to_yaml(config))


def save_checkpoint(run_dir: Path, checkpoint: dict[str, Any], keep_epoch: bool) -> None:
    """Write ``checkpoint`` (with ``epoch`` and ``learner`` entries) atomically as
    ``latest.pt``, and as ``epoch_<k>.pt`` too when ``keep_epoch``."""
    directory = run_dir / "checkpoints"
    checkpoint = {**checkpoint, "version": uavcb.__version__}
    names = [CHECKPOINT, *([f"epoch_{checkpoint['epoch']}.pt"] if keep_epoch else [])]
    for name in names:
        _replace(directory / name, lambda tmp: torch.save(checkpoint, tmp))


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint file; a missing or corrupt file raises InputError naming it."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError as error:
        raise InputError(f"checkpoint not found: {path}") from error
    except Exception as error:  # noqa: BLE001 - torch raises many types on corrupt files
        raise InputError(f"corrupt checkpoint {path}: {type(error).__name__}") from error
    if not isinstance(checkpoint, dict) or not {"epoch", "learner"} <= checkpoint.keys():
        raise InputError(f"corrupt checkpoint {path}: missing fields")
    return checkpoint


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
    """``summary.json``, stamped with the time the run finished."""
    summary["finished"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    _write_text(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")


class MetricsWriter:
    """``metrics.csv`` (fixed header from the first row) and TensorBoard scalars.

    Resuming at ``start_epoch`` keeps the CSV rows of earlier epochs and drops later ones (an
    interrupted run wrote them after its last checkpoint).
    """

    def __init__(self, run_dir: Path, start_epoch: int) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.path = run_dir / "metrics.csv"
        self.header: list[str] | None = None
        if start_epoch > 0 and self.path.exists():
            with self.path.open(newline="") as handle:
                rows = list(csv.DictReader(handle))
            self.header = list(rows[0].keys()) if rows else None
            kept = [row for row in rows if int(row["epoch"]) < start_epoch]
            self._rewrite(kept)
        elif self.path.exists():
            self.path.unlink()
        self.tensorboard = SummaryWriter(str(run_dir / "tb"), purge_step=start_epoch or None)

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as handle:
                if self.header is None:
                    return
                writer = csv.DictWriter(handle, fieldnames=self.header)
                writer.writeheader()
                writer.writerows(rows)

        _replace(self.path, write)

    def write(self, epoch: int, row: dict[str, float]) -> None:
        """Append one epoch's scalars (non-finite values go to the CSV only)."""
        record = {"epoch": epoch, **row}
        if self.header is None:
            self.header = list(record.keys())
            self._rewrite([])
        unknown = set(record) - set(self.header)
        if unknown:
            raise RuntimeError(f"metrics not in the CSV header: {sorted(unknown)}")
        with self.path.open("a", newline="") as handle:
            csv.DictWriter(handle, fieldnames=self.header).writerow(record)
        for key, value in row.items():
            if math.isfinite(value):
                self.tensorboard.add_scalar(key, value, epoch)

    def close(self) -> None:
        """Flush and close the TensorBoard writer."""
        self.tensorboard.close()


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far [MiB] (``getrusage`` ``ru_maxrss``)."""
    unit = 1 if sys.platform == "darwin" else 1024  # ru_maxrss: bytes on macOS, KiB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit / 2**20


def memory_usage(device: str, start_rss_mib: float, rollout_bytes: int) -> dict[str, float]:
    """The ``memory`` entry of ``summary.json``.

    * ``peak_rss_mib``: peak resident memory of the process that trained (the one that finished
      a resumed run) [MiB]. It includes the interpreter, torch and its libraries (~300+ MiB
      before any run) and whatever the process ran earlier: per run only when the process ran
      nothing else (the sweep's local, Ray and Slurm backends give each run its own process).
    * ``start_rss_mib``: the same peak when the run started, so that the difference bounds what
      the run added [MiB].
    * ``rollout_bytes``: exact size of one epoch's rollout tensors [bytes].
    * ``cuda_max_allocated_mib``: ``torch.cuda.max_memory_allocated`` since the run started, on
      a CUDA device only [MiB].
    """
    usage = {
        "peak_rss_mib": peak_rss_mib(),
        "start_rss_mib": start_rss_mib,
        "rollout_bytes": rollout_bytes,
    }
    if torch.device(device).type == "cuda":
        usage["cuda_max_allocated_mib"] = torch.cuda.max_memory_allocated(device) / 2**20
    return usage
