"""The training loop of every learner: collect -> update -> log -> evaluate -> checkpoint.

:func:`train` reads top to bottom; the run directory (provenance, checkpoints, metrics) is
:mod:`uavcb.runs.store`, its one-writer lock :mod:`uavcb.runs.lock` and the config
:mod:`uavcb.runs.config`. Resuming continues from the latest checkpoint and reproduces an
uninterrupted run's metrics (CPU, same seed).
"""

from __future__ import annotations

import logging
import math
import time
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import torch
from tqdm import tqdm

from uavcb.algos.base import Learner, collect_rollout
from uavcb.env.core import Task, UVAAEnv
from uavcb.runs.config import (
    ConfigError,
    TrainConfig,
    build_learner,
    config_to_yaml,
    dotted,
    load_config,
    make_env,
    structured,
)
from uavcb.runs.lock import RunLock, lock_file, run_lock
from uavcb.runs.policy import DeterministicPolicy
from uavcb.runs.scoring import outcome_metrics, score_tasks
from uavcb.runs.store import (
    CHECKPOINT,
    MetricsWriter,
    check_resumable,
    create_run_dir,
    load_checkpoint,
    memory_usage,
    peak_rss_mib,
    save_checkpoint,
    write_config,
    write_summary,
)

__all__ = ["RESUMABLE_CHANGES", "SUMMARY_PROTOCOLS", "evaluate_on_tasks", "train"]

logger = logging.getLogger(__name__)

RESUMABLE_CHANGES: tuple[str, ...] = (
    "name",
    "runs_dir",
    "epochs",
    "eval_every",
    "checkpoint_every",
    "keep_checkpoints",
    "num_threads",
)
"""Config keys a resumed run may change: where it lives (the directory was found through them),
its budget and its bookkeeping, not what it learns."""

SUMMARY_PROTOCOLS: dict[str, str] = {
    "initial_eval": "raw",
    "final_eval": "raw",
    "deployed_eval": "deployed",
}
"""The protocol (:data:`~uavcb.runs.scoring.PROTOCOLS`) of each score in ``summary.json``, all
on the run's ``run-eval`` task set: the training curve ``eval/*`` is the raw policy's, the
deployed score is what ``uavcb evaluate`` reports."""


@torch.no_grad()
def evaluate_on_tasks(learner: Learner, env: UVAAEnv, tasks: Task) -> dict[str, float]:
    """Deterministic actions on a fixed task set in ``env`` (the ``raw`` protocol of the training
    curve): :func:`~uavcb.runs.scoring.outcome_metrics` ``eval/reward``, ``eval/rate_bps``, ..."""
    observation = env.reset(task=tasks)
    output = learner.act(observation.obs, observation.state, deterministic=True)
    result = env.step(output.actions)
    return outcome_metrics("eval", result.reward, result.info)


def continued_config(requested: TrainConfig, saved: TrainConfig) -> TrainConfig:
    """The config a resumed run continues with: the saved one, with the requested changes of
    :data:`RESUMABLE_CHANGES` applied (and logged).

    Raises:
        ConfigError: the request changes anything else; the message names each key.
    """
    wanted, kept = dotted(structured(requested)), dotted(structured(saved))
    changed = sorted(key for key in wanted if wanted[key] != kept.get(key))
    refused = [key for key in changed if key not in RESUMABLE_CHANGES]
    if refused:
        raise ConfigError(
            f"cannot resume {saved.run_dir} with other values of "
            + ", ".join(f"{key} ({kept.get(key)!r} -> {wanted[key]!r})" for key in refused)
            + f"; only {', '.join(RESUMABLE_CHANGES)} may change on --resume"
        )
    for key in changed:
        logger.info("resuming %s with %s = %r (was %r)", saved.run_dir, key, wanted[key], kept[key])
    return replace(saved, **{key: getattr(requested, key) for key in changed})


def train(
    config: TrainConfig,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    lock: RunLock | None = None,
) -> Path:
    """Train ``config`` into its run directory and return the directory.

    A run directory has one writer (:mod:`uavcb.runs.lock`): once the config has proved
    buildable (nothing is written on bad input), ``train`` holds the directory's lock until it
    returns, from before it reads, replaces or deletes anything there. ``lock`` is that lock
    when the caller holds it already (a sweep's cell decides under it what the run needs); else
    ``train`` takes it.

    Raises:
        RunBusy: another process is writing the run directory; nothing was touched.
        FileExistsError: the run directory exists and neither ``resume`` nor ``force``.
        FileNotFoundError: ``resume`` without a checkpoint.
        ValueError: ``resume`` with a checkpoint that is not valid.
        ConfigError: ``resume`` with changes other than :data:`RESUMABLE_CHANGES`, or a CUDA
            device on a machine without one.
        ValueError: ``lock`` is the lock of another directory.
    """
    if lock is not None and lock.path != lock_file(config.run_dir):
        raise ValueError(f"lock is the lock of {lock.run_dir}, not of {config.run_dir}")
    torch.set_num_threads(config.num_threads)
    start_rss_mib = peak_rss_mib()
    run_dir = config.run_dir
    # Built from the request: a resumed run continues with it (continued_config refuses others).
    env = make_env(config, config.tasks_per_epoch, seed=config.seed)
    eval_env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    eval_tasks = eval_env.sample_tasks()
    learner = build_learner(config, env)
    with nullcontext(lock) if lock is not None else run_lock(run_dir):
        if resume:
            check_resumable(run_dir)
            saved = load_config(run_dir / "config.yaml")
            config = continued_config(config, saved)
        else:
            create_run_dir(config, force)
        if env.device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(env.device)

        start_epoch, summary, last_eval = 0, {}, {}
        if resume:
            checkpoint = load_checkpoint(run_dir / "checkpoints" / CHECKPOINT)
            learner.load_state_dict(checkpoint["learner"])
            if config != saved:  # the applied budget changes, once the checkpoint has loaded
                write_config(run_dir, config)
            env.generator.set_state(checkpoint["env_generator"])
            start_epoch = int(checkpoint["epoch"])
            summary = dict(checkpoint.get("summary", {}))
            last_eval = dict(checkpoint.get("last_eval", {}))
        else:
            summary["initial_eval"] = evaluate_on_tasks(learner, eval_env, eval_tasks)
        metrics = MetricsWriter(run_dir, start_epoch)
        wall_start = time.perf_counter() - float(summary.get("wall_time_s", 0.0))
        rollout_bytes = 0
        bar = tqdm(
            range(start_epoch, config.epochs),
            initial=start_epoch,
            total=config.epochs,
            disable=not progress,
            desc=config.run_name,
            dynamic_ncols=True,
        )
        try:
            for epoch in bar:
                tick = time.perf_counter()
                rollout, info = collect_rollout(env, learner)
                tock = time.perf_counter()
                losses = learner.update(rollout)
                done = time.perf_counter()
                if not rollout_bytes:  # the same every epoch: measured once
                    rollout_bytes = sum(t.numel() * t.element_size() for t in rollout)

                row = outcome_metrics("train", rollout.reward, info)
                row.update({k if "/" in k else f"losses/{k}": v for k, v in losses.items()})
                row["timers/rollout_s"] = tock - tick
                row["timers/update_s"] = done - tock
                row["train/episodes_per_s"] = config.tasks_per_epoch / max(done - tick, 1e-9)
                is_last = epoch == config.epochs - 1
                evaluated = epoch % config.eval_every == 0 or is_last
                if evaluated:
                    last_eval = evaluate_on_tasks(learner, eval_env, eval_tasks)
                row.update(
                    {key: value if evaluated else math.nan for key, value in last_eval.items()}
                )
                metrics.write(epoch, row)
                bar.set_postfix(
                    reward=f"{row['train/reward']:.1f}",
                    rate=f"{row['train/rate_bps']:.3g}",
                    energy=f"{row['train/energy_j']:.0f}",
                    eps=f"{row['train/episodes_per_s']:.0f}",
                )

                if (epoch + 1) % config.checkpoint_every == 0 or is_last:
                    summary["wall_time_s"] = time.perf_counter() - wall_start
                    checkpoint = {
                        "epoch": epoch + 1,
                        "learner": learner.state_dict(),
                        "env_generator": env.generator.get_state(),
                        "config": config_to_yaml(config),
                        "summary": summary,
                        "last_eval": last_eval,
                    }
                    save_checkpoint(run_dir, checkpoint, keep_epoch=config.keep_checkpoints)
        finally:
            metrics.close()
            bar.close()
        summary["final_eval"] = last_eval
        summary["wall_time_s"] = time.perf_counter() - wall_start
        summary["memory"] = memory_usage(config.device, start_rss_mib, rollout_bytes)
        # after the training's time and memory are measured
        deployed = DeterministicPolicy(str(run_dir), config, learner)
        deployed_env = deployed.make_env(config.eval_tasks, seed=config.eval_seed)
        summary["deployed_eval"] = score_tasks(deployed, deployed_env, eval_tasks)
        summary["protocols"] = {"task_set": "run-eval", **SUMMARY_PROTOCOLS}
        write_summary(run_dir, summary)
        return run_dir
