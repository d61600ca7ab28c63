"""The training loop of every learner: collect -> update -> log -> evaluate -> checkpoint.

:func:`train_runs` trains R runs that differ only in their seed, name, E_ref scale and the
learner's per-run values (:func:`batch_values`) in one process, on a batched learner
(:class:`~uavcb.algos.base.BatchedLearner`): each run draws its tasks from its own env
generator, the R batches are stepped as one env of R T tasks, and each run writes its own,
ordinary run directory (config, metrics, checkpoints), resumable alone or batched.
:func:`train` is one run. Both read top to bottom; the run directory (provenance, checkpoints,
metrics) is :mod:`uavcb.runs.store`, its one-writer lock :mod:`uavcb.runs.lock` and the config
:mod:`uavcb.runs.config`. Resuming continues from the latest checkpoint and reproduces an
uninterrupted run's metrics (CPU, same seed).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import torch
from tqdm import tqdm

from uavcb.algos.base import BatchedLearner, Learner, collect_rollout, update_runs
from uavcb.algos.common import OnPolicyLearner
from uavcb.env.core import Task, UVAAEnv
from uavcb.env.features import RewardConfig
from uavcb.registry import get_algorithm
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
    checkpoint_epoch,
    create_run_dir,
    has_checkpoint,
    load_checkpoint,
    memory_usage,
    peak_rss_mib,
    save_checkpoint,
    write_config,
    write_summary,
)
from uavcb.scenario import Scenario

__all__ = [
    "RESUMABLE_CHANGES",
    "SUMMARY_PROTOCOLS",
    "check_batchable",
    "evaluate_on_tasks",
    "run_outcome_metrics",
    "train",
    "train_batches",
    "train_runs",
]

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


def run_outcome_metrics(
    prefix: str, reward: torch.Tensor, info: Mapping[str, torch.Tensor], runs: int
) -> list[dict[str, float]]:
    """:func:`outcome_metrics` of each run's slots of a run-major batch (``reward [R T, N]``,
    ``info`` of ``[R T, ...]`` tensors)."""
    rewards = reward.unflatten(0, (runs, -1))
    infos = {key: value.unflatten(0, (runs, -1)) for key, value in info.items()}
    return [
        outcome_metrics(prefix, rewards[run], {key: value[run] for key, value in infos.items()})
        for run in range(runs)
    ]


@torch.no_grad()
def evaluate_runs(learner: Learner, env: UVAAEnv, tasks: Task, runs: int) -> list[dict[str, float]]:
    """Each run's deterministic actions on a fixed task set (``tasks``: each run's set, run-major
    ``[R E, ...]``): ``eval/reward``, ``eval/rate_bps``, ... per run."""
    observation = env.reset(task=tasks)
    output = learner.act(observation.obs, observation.state, deterministic=True)
    result = env.step(output.actions)
    return run_outcome_metrics("eval", result.reward, result.info, runs)


def evaluate_on_tasks(learner: Learner, env: UVAAEnv, tasks: Task) -> dict[str, float]:
    """Deterministic actions of a learner of one run on a fixed task set in ``env`` (the ``raw``
    protocol of the training curve): :func:`~uavcb.runs.scoring.outcome_metrics`
    ``eval/reward``, ``eval/rate_bps``, ..."""
    return evaluate_runs(learner, env, tasks, 1)[0]


BATCH_SHARED_EXCEPT: tuple[str, ...] = ("seed", "name")
"""Config keys in which the runs of one batch may differ (everything else shapes or steers
what every run of a batched learner computes), besides :func:`batch_values`."""

BATCH_VALUES: tuple[str, ...] = (
    *(f"env.reward.{item.name}" for item in fields(RewardConfig)),
    "scenario.bs_azimuth_range_rad",
)
"""Env and scenario values in which the runs of one batch may differ too: the reward's
weights, penalty and scale factors, which the batch env applies task by task
(:meth:`~uavcb.env.core.UVAAEnv.set_run_rewards`), and what only steers the tasks a run draws
(each run draws its training and evaluation tasks from its own scenario). The learner's own are
its ``batch_values`` (:func:`batch_values`)."""


def _learner_batch_values(config: TrainConfig) -> tuple[str, ...]:
    """The learner config fields that may differ between the runs of a batch (a learner's
    ``batch_values``, e.g. HATRPO's ``max_kl`` and ``critic_lr``)."""
    return tuple(getattr(get_algorithm(config.algo).learner, "batch_values", ()))


def batch_values(config: TrainConfig) -> tuple[str, ...]:
    """The config keys, besides :data:`BATCH_SHARED_EXCEPT`, in which the runs of a batch of
    ``config``'s algorithm may differ: :data:`BATCH_VALUES` and the learner's
    ``learner.<field>`` values."""
    return BATCH_VALUES + tuple(f"learner.{name}" for name in _learner_batch_values(config))


def batch_group(config: TrainConfig) -> TrainConfig:
    """``config`` with what the runs of one batch may differ in (:func:`batch_values`) set to
    one value: configs of one group can train as one batch (:func:`check_batchable`; name and
    place aside)."""
    env = replace(config.env, reward=RewardConfig())
    scenario = replace(config.scenario, bs_azimuth_range_rad=Scenario().bs_azimuth_range_rad)
    defaults = {item.name: item.default for item in fields(config.learner)}  # valid values
    free = {name: defaults[name] for name in _learner_batch_values(config)}
    learner = replace(config.learner, **free)
    return replace(config, seed=0, name="", env=env, scenario=scenario, learner=learner)


def check_batchable(configs: Sequence[TrainConfig]) -> None:
    """``configs`` can train as one batch: one or more runs of a batched algorithm that differ
    only in :data:`BATCH_SHARED_EXCEPT` and :func:`batch_values`, in distinct run directories.

    Raises:
        ConfigError: they cannot (the message names the algorithm or the first differing key).
    """
    if not configs:
        raise ConfigError("no runs to train")
    first = configs[0]
    if len(configs) > 1 and not get_algorithm(first.algo).batched:
        raise ConfigError(f"{first.algo} does not train several runs at once; train each seed")
    free = BATCH_SHARED_EXCEPT + batch_values(first)
    shared = {k: v for k, v in dotted(structured(first)).items() if k not in free}
    for config in configs[1:]:
        other = dotted(structured(config))
        for key, value in shared.items():
            if other.get(key) != value:
                raise ConfigError(
                    f"runs of one batch differ only in {', '.join(free)}; {config.run_name} "
                    f"has {key}={other.get(key)!r}, {first.run_name} {value!r}"
                )
    dirs = [config.run_dir for config in configs]
    if len(set(dirs)) != len(dirs):
        raise ConfigError(f"runs of one batch need distinct run directories, got {dirs}")


@dataclass
class _Run:
    """One run of a batch: its config, task env and bookkeeping."""

    config: TrainConfig
    env: UVAAEnv
    """Draws the run's tasks from its own generator (seeded by the run's seed)."""
    summary: dict = field(default_factory=dict)
    last_eval: dict[str, float] = field(default_factory=dict)
    checkpoint: dict = field(default_factory=dict)
    """The checkpoint it resumes from (empty: it starts at epoch 0)."""
    saved: TrainConfig | None = None
    """The config saved in its directory, when it resumes."""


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
    """Train ``config`` into its run directory and return the directory (:func:`train_runs` of
    one run)."""
    return train_runs([config], resume, force, progress, None if lock is None else [lock])[0]


def train_runs(
    configs: Sequence[TrainConfig],
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    locks: Sequence[RunLock] | None = None,
) -> list[Path]:
    """Train R runs (``configs``, differing only in seed, name and :func:`batch_values`) at
    once, each into its run directory, and return the directories.

    A run directory has one writer (:mod:`uavcb.runs.lock`): once the configs have proved
    buildable (nothing is written on bad input), ``train_runs`` holds every directory's lock
    until it returns, from before it reads, replaces or deletes anything there. ``locks`` are
    those locks, in run order, when the caller holds them already (a sweep's cell decides under
    them what the runs need); else ``train_runs`` takes them. With ``resume``, a run that has a
    checkpoint continues from it and a run directory without one (a run killed before its first
    checkpoint) starts again from epoch 0; all runs must resume from the same epoch.

    Raises:
        RunBusy: another process is writing a run directory; nothing was touched.
        FileExistsError: a run directory exists and neither ``resume`` nor ``force``.
        FileNotFoundError: ``resume`` of a run directory that does not exist.
        ValueError: ``resume`` with a checkpoint that is not valid.
        ConfigError: the configs cannot train as one batch (:func:`check_batchable`), their
            checkpoints are at different epochs, ``resume`` with changes other than
            :data:`RESUMABLE_CHANGES`, or a CUDA device on a machine without one.
        ValueError: ``locks`` are not the locks of the run directories.
    """
    check_batchable(configs)
    if locks is not None:
        if len(locks) != len(configs):
            raise ValueError(f"{len(locks)} locks for {len(configs)} runs")
        for lock, c in zip(locks, configs, strict=True):
            if lock.path != lock_file(c.run_dir):
                raise ValueError(f"lock is the lock of {lock.run_dir}, not of {c.run_dir}")
    first, n_runs = configs[0], len(configs)
    torch.set_num_threads(first.num_threads)
    start_rss_mib = peak_rss_mib()
    # Built from the request: a resumed run continues with it (continued_config refuses others).
    runs = [_Run(c, make_env(c, c.tasks_per_epoch, seed=c.seed)) for c in configs]
    # One env steps all runs' tasks, each run's scored with its own reward (BATCH_VALUES).
    env = make_env(first, n_runs * first.tasks_per_epoch, seed=first.seed)
    eval_env = make_env(first, n_runs * first.eval_tasks, seed=first.eval_seed)
    rewards = [c.env.reward for c in configs]
    env.set_run_rewards(rewards)
    eval_env.set_run_rewards(rewards)
    eval_sets = [make_env(c, c.eval_tasks, seed=c.eval_seed).sample_tasks() for c in configs]
    eval_tasks = Task.concatenate(eval_sets)
    seeds = tuple(c.seed for c in configs)
    learner = build_learner(first, env, seeds=seeds if n_runs > 1 else None)
    per_run = {
        name: [getattr(c.learner, name) for c in configs] for name in _learner_batch_values(first)
    }
    differing = {name: values for name, values in per_run.items() if len(set(values)) > 1}
    if differing and isinstance(learner, OnPolicyLearner):  # built with the first run's values
        learner.set_run_values(differing)
    with ExitStack() as held:
        if locks is None:
            for c in configs:
                held.enter_context(run_lock(c.run_dir))
        for run in runs:
            _open_run_dir(run, resume, force)
        start_epoch = _start_epoch(runs)
        if env.device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(env.device)
        config = runs[0].config  # the budget, shared by the runs
        if start_epoch:
            states = [run.checkpoint["learner"] for run in runs]
            if isinstance(learner, BatchedLearner):
                learner.load_run_state_dicts(states)
            else:
                learner.load_state_dict(states[0])
            for run in runs:
                if run.config != run.saved:  # the applied budget changes, once loaded
                    write_config(run.config.run_dir, run.config)
                run.env.generator.set_state(run.checkpoint["env_generator"])
                run.summary = dict(run.checkpoint.get("summary", {}))
                run.last_eval = dict(run.checkpoint.get("last_eval", {}))
        else:
            initial = evaluate_runs(learner, eval_env, eval_tasks, n_runs)
            for run, outcome in zip(runs, initial, strict=True):
                run.summary["initial_eval"] = outcome
        writers = [MetricsWriter(run.config.run_dir, start_epoch) for run in runs]
        wall_start = time.perf_counter() - float(runs[0].summary.get("wall_time_s", 0.0))
        rollout_bytes = 0
        bar = tqdm(
            range(start_epoch, config.epochs),
            initial=start_epoch,
            total=config.epochs,
            disable=not progress,
            desc=config.run_name + (f" +{n_runs - 1}" if n_runs > 1 else ""),
            dynamic_ncols=True,
        )
        try:
            for epoch in bar:
                tick = time.perf_counter()
                drawn = [run.env.sample_tasks() for run in runs]  # each run's own generator
                tasks = Task.concatenate(drawn)
                rollout, info = collect_rollout(env, learner, tasks)
                tock = time.perf_counter()
                losses = update_runs(learner, rollout)
                done = time.perf_counter()
                if not rollout_bytes:  # the same every epoch: measured once
                    rollout_bytes = sum(t.numel() * t.element_size() for t in rollout)

                is_last = epoch == config.epochs - 1
                evaluated = epoch % config.eval_every == 0 or is_last
                if evaluated:
                    outcomes = evaluate_runs(learner, eval_env, eval_tasks, n_runs)
                    for run, outcome in zip(runs, outcomes, strict=True):
                        run.last_eval = outcome
                train_rows = run_outcome_metrics("train", rollout.reward, info, n_runs)
                for run, writer, row, run_losses in zip(
                    runs, writers, train_rows, losses, strict=True
                ):
                    row.update({k if "/" in k else f"losses/{k}": v for k, v in run_losses.items()})
                    row["timers/rollout_s"] = tock - tick
                    row["timers/update_s"] = done - tock
                    row["train/episodes_per_s"] = config.tasks_per_epoch / max(done - tick, 1e-9)
                    row.update(
                        {k: value if evaluated else math.nan for k, value in run.last_eval.items()}
                    )
                    writer.write(epoch, row)
                bar.set_postfix(
                    reward=f"{train_rows[0]['train/reward']:.1f}",
                    rate=f"{train_rows[0]['train/rate_bps']:.3g}",
                    energy=f"{train_rows[0]['train/energy_j']:.0f}",
                    eps=f"{n_runs * train_rows[0]['train/episodes_per_s']:.0f}",
                )

                if (epoch + 1) % config.checkpoint_every == 0 or is_last:
                    wall_time_s = time.perf_counter() - wall_start
                    for index, run in enumerate(runs):
                        run.summary["wall_time_s"] = wall_time_s
                        checkpoint = {
                            "epoch": epoch + 1,
                            "learner": learner.state_dict(index)
                            if isinstance(learner, BatchedLearner)
                            else learner.state_dict(),
                            "env_generator": run.env.generator.get_state(),
                            "config": config_to_yaml(run.config),
                            "summary": run.summary,
                            "last_eval": run.last_eval,
                        }
                        save_checkpoint(
                            run.config.run_dir, checkpoint, keep_epoch=config.keep_checkpoints
                        )
        finally:
            for writer in writers:
                writer.close()
            bar.close()
        memory = memory_usage(config.device, start_rss_mib, rollout_bytes)
        wall_time_s = time.perf_counter() - wall_start
        for index, run in enumerate(runs):
            run.summary["final_eval"] = run.last_eval
            run.summary["wall_time_s"] = wall_time_s
            run.summary["memory"] = memory
            # after the training's time and memory are measured
            run.summary["deployed_eval"] = _deployed_eval(
                run.config, learner, index, eval_sets[index]
            )
            run.summary["protocols"] = {"task_set": "run-eval", **SUMMARY_PROTOCOLS}
            write_summary(run.config.run_dir, run.summary)
        return [run.config.run_dir for run in runs]


def _deployed_eval(
    config: TrainConfig, learner: Learner, run: int, tasks: Task
) -> dict[str, float]:
    """Run ``run``'s score on its ``run-eval`` task set under the ``deployed`` protocol (what
    ``uavcb evaluate`` reports), by a learner of that run alone."""
    env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    if isinstance(learner, BatchedLearner) and learner.n_runs > 1:
        solo = build_learner(config, env)
        solo.load_state_dict(learner.state_dict(run))
        learner = solo
    deployed = DeterministicPolicy(str(config.run_dir), config, learner)
    return score_tasks(deployed, deployed.make_env(config.eval_tasks, seed=config.eval_seed), tasks)


def _open_run_dir(run: _Run, resume: bool, force: bool) -> None:
    """Prepare ``run``'s directory (under its lock): a run resuming from a checkpoint gets the
    saved config with the allowed changes and the checkpoint (nothing is written yet); any
    other run a new directory (a run directory without a checkpoint is started again when
    resuming).

    Raises:
        FileNotFoundError: ``resume`` of a directory that does not exist.
        InputError: a corrupt checkpoint (the run is left as it is).
    """
    run_dir = run.config.run_dir
    if resume and has_checkpoint(run_dir):
        run.saved = load_config(run_dir / "config.yaml")
        run.config = continued_config(run.config, run.saved)
        run.checkpoint = load_checkpoint(run_dir / "checkpoints" / CHECKPOINT)
        return
    if resume and not run_dir.is_dir():
        raise FileNotFoundError(f"cannot resume: no run directory {run_dir} (no checkpoint)")
    if resume:
        logger.info("%s has no checkpoint yet: training it from epoch 0", run_dir)
    create_run_dir(run.config, force or resume)


def _start_epoch(runs: Sequence[_Run]) -> int:
    """The epoch every run resumes from (0 for new runs).

    Raises:
        ConfigError: the runs' checkpoints are at different epochs.
    """
    epochs = [int(run.checkpoint.get("epoch", 0)) for run in runs]
    if len(set(epochs)) > 1:
        raise ConfigError(
            "runs of one batch resume from one epoch; these are at "
            + ", ".join(
                f"{run.config.run_name}: {epoch}" for run, epoch in zip(runs, epochs, strict=True)
            )
        )
    return epochs[0]


def train_batches(
    configs: Sequence[TrainConfig], resume: bool = False, force: bool = False, progress: bool = True
) -> list[Path]:
    """Train ``configs`` (runs of one config at several seeds) in as few batches as they allow
    and return their directories in order: one :func:`train_runs` batch per resume epoch.

    Raises:
        What :func:`train_runs` raises.
    """
    groups: dict[int, list[int]] = {}
    for index, config in enumerate(configs):
        epoch = checkpoint_epoch(config.run_dir) if resume else 0
        groups.setdefault(epoch, []).append(index)
    run_dirs: dict[int, Path] = {}
    for indices in groups.values():
        trained = train_runs([configs[i] for i in indices], resume, force, progress)
        run_dirs.update(zip(indices, trained, strict=True))
    return [run_dirs[index] for index in range(len(configs))]
