"""One training loop for every learner: rollouts, updates, evaluation, logging, checkpoints.

A run lives in ``runs/<name>/``:

* ``config.yaml`` — the resolved :class:`TrainConfig`;
* ``meta.json`` — seed, package version, git commit, command line, start time;
* ``metrics.csv`` — one row per epoch: ``train/*``, ``losses/*``, ``timers/*`` and, every
  ``eval_every`` epochs, ``eval/*`` (deterministic actions on a fixed seeded task set);
* ``tb/`` — the same scalars as TensorBoard events;
* ``checkpoints/latest.pt`` (and ``epoch_<k>.pt``) — everything needed to resume exactly;
* ``summary.json`` — initial and final evaluation, wall time, peak memory
  (:func:`memory_usage`), when the run finished.

An existing run directory is never overwritten without ``force``; ``resume`` continues from the
latest checkpoint and reproduces an uninterrupted run's metrics (CPU, same seed).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import os
import resource
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from tqdm import tqdm

import uavcb
from uavcb.algos.base import EnvSpec, Learner, Rollout
from uavcb.env.core import ACTION_DIM, EnvConfig, Task, UVAAEnv
from uavcb.registry import ALGORITHMS, AlgorithmSpec, get_algorithm
from uavcb.scenario import Scenario
from uavcb.validation import check_choice, check_int

__all__ = [
    "TrainConfig",
    "RUN_PRESETS",
    "ConfigError",
    "build_config",
    "config_to_yaml",
    "load_config",
    "make_env",
    "build_learner",
    "evaluate_on_tasks",
    "train",
    "load_learner",
    "memory_usage",
    "peak_rss_mib",
]

logger = logging.getLogger(__name__)

_DTYPES = {"float32": torch.float32, "float64": torch.float64}


class ConfigError(ValueError):
    """A bad configuration key or value (one line, naming the key)."""


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """An experiment: algorithm, scenario, env, learner hyperparameters and the loop's budget."""

    algo: str = "hatrpo-ucb"
    """Registered algorithm name (``uavcb list``)."""
    seed: int = 0
    """Seed of env tasks, network initialisation and action sampling."""
    epochs: int = 2000
    """Training epochs; one epoch = one batch of tasks then one update."""
    tasks_per_epoch: int = 200
    """One-slot episodes per epoch (paper: 2000 x 200 = 4e5 episodes)."""
    eval_every: int = 20
    """Evaluate every this many epochs (and at the last)."""
    eval_tasks: int = 256
    """Size of the fixed evaluation task set."""
    eval_seed: int = 12345
    """Seed of the evaluation task set (the same for every run)."""
    checkpoint_every: int = 100
    """Write a checkpoint every this many epochs (and at the last)."""
    keep_checkpoints: bool = False
    """Keep ``epoch_<k>.pt`` files besides ``latest.pt``."""
    device: str = "cpu"
    """Torch device of the env and the networks."""
    dtype: str = "float32"
    """Floating dtype: float32 or float64."""
    num_threads: int = 1
    """Torch intra-op threads (1 is fastest for 64-unit networks; see DESIGN.md)."""
    name: str = ""
    """Run name; empty = '<algo>-s<seed>'."""
    runs_dir: str = "runs"
    """Parent directory of run directories."""
    scenario: Scenario = field(default_factory=Scenario)
    """The physical scenario."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Observation, global state and reward."""
    learner: Any = None
    """The algorithm's own config dataclass (set from the registry)."""

    def __post_init__(self) -> None:
        check_choice(self, "algo", ALGORITHMS)
        check_int(
            self,
            "epochs",
            "tasks_per_epoch",
            "eval_every",
            "eval_tasks",
            "checkpoint_every",
            "num_threads",
        )
        check_choice(self, "dtype", _DTYPES)
        try:
            torch.device(self.device)
        except RuntimeError as error:
            raise ValueError(f"device is not a torch device: {self.device!r}") from error

    @property
    def run_name(self) -> str:
        """Name of the run directory."""
        return self.name or f"{self.algo}-s{self.seed}"

    @property
    def run_dir(self) -> Path:
        """``runs_dir / run_name``."""
        return Path(self.runs_dir) / self.run_name

    @property
    def torch_dtype(self) -> torch.dtype:
        """The torch dtype."""
        return _DTYPES[self.dtype]


RUN_PRESETS: dict[str, dict[str, Any]] = {
    "quick": {"epochs": 300, "tasks_per_epoch": 200, "eval_every": 20, "checkpoint_every": 50},
    "paper": {"epochs": 2000, "tasks_per_epoch": 200, "eval_every": 20, "checkpoint_every": 100},
}
"""Budget presets: ``quick`` (minutes on one core) and ``paper`` (4e5 episodes)."""


def _schema(spec: AlgorithmSpec) -> Any:
    """The structured OmegaConf schema of a run of ``spec`` with its preset applied."""
    base = TrainConfig(algo=spec.name, learner=spec.config_factory())
    schema = _writable(OmegaConf.structured(base))
    return OmegaConf.merge(schema, OmegaConf.create(spec.overrides))


def _writable(node: DictConfig) -> DictConfig:
    """``node`` with its read-only flags cleared, recursively: OmegaConf 2.3 (hydra's pin) marks
    the nodes of frozen dataclasses read-only, which would refuse every override."""
    OmegaConf.set_readonly(node, None)
    for value in node.values():
        if isinstance(value, DictConfig):
            _writable(value)
    return node


def _to_config(node: Any) -> TrainConfig:
    try:
        config = _with_tuples(OmegaConf.to_object(node))
    except OmegaConfBaseException as error:
        raise ConfigError(_one_line(error)) from error
    except ValueError as error:  # a dataclass's own validation
        raise ConfigError(str(error)) from error
    if not isinstance(config, TrainConfig):
        raise ConfigError("configuration does not describe a TrainConfig")
    return config


def _with_tuples(config: Any) -> Any:
    """``config`` with its ``tuple`` fields as tuples, through nested dataclasses: OmegaConf 2.3
    (hydra's pin) returns them as lists, 2.4 as tuples."""
    changes = {}
    for item in dataclasses.fields(config):
        value = getattr(config, item.name)
        if isinstance(value, list) and str(item.type).startswith("tuple"):
            changes[item.name] = tuple(value)
        elif dataclasses.is_dataclass(value):
            changes[item.name] = _with_tuples(value)
    return dataclasses.replace(config, **changes)


def _one_line(error: OmegaConfBaseException) -> str:
    message = str(error).splitlines()[0] if str(error) else type(error).__name__
    key = getattr(error, "full_key", None)
    return f"{key}: {message}" if key and key not in message else message


def build_config(
    algo: str,
    preset: str | None = None,
    overrides: Sequence[str] = (),
    for_training: bool = True,
) -> TrainConfig:
    """Resolve algorithm preset, run preset and ``key=value`` overrides into a TrainConfig.

    ``for_training=False`` allows fixed policies (formations), which are only evaluated.

    Raises:
        ConfigError: unknown algorithm, preset or key, or a bad value (one line).
    """
    try:
        spec = get_algorithm(algo)
    except KeyError as error:
        raise ConfigError(str(error.args[0])) from error
    if not spec.trainable and for_training:
        raise ConfigError(
            f"{algo} is a fixed policy with nothing to train; use `uavcb evaluate {algo}`"
        )
    if preset is not None and preset not in RUN_PRESETS:
        raise ConfigError(f"preset must be one of {sorted(RUN_PRESETS)}, got {preset!r}")
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override must look like key=value, got {item!r}")
        if item.split("=", 1)[0].strip() == "algo":
            raise ConfigError("choose the algorithm with --algo, not algo=...")
    try:
        node = _schema(spec)
        if preset is not None:
            node = OmegaConf.merge(node, OmegaConf.create(RUN_PRESETS[preset]))
        node = OmegaConf.merge(node, OmegaConf.from_dotlist(list(overrides)))
    except OmegaConfBaseException as error:
        raise ConfigError(_one_line(error)) from error
    return _to_config(node)


def config_to_yaml(config: TrainConfig) -> str:
    """The resolved config as YAML."""
    return OmegaConf.to_yaml(OmegaConf.structured(config))


def load_config(path: Path) -> TrainConfig:
    """Read a ``config.yaml`` written by :func:`train` (validated against the schema)."""
    try:
        raw = OmegaConf.load(path)
    except (OSError, ValueError) as error:
        raise ConfigError(f"cannot read {path}: {error}") from error
    algo = raw.get("algo") if hasattr(raw, "get") else None
    try:
        spec = get_algorithm(str(algo))
    except KeyError as error:
        raise ConfigError(f"{path}: {error.args[0]}") from error
    try:
        node = OmegaConf.merge(_schema(spec), raw)
    except OmegaConfBaseException as error:
        raise ConfigError(f"{path}: {_one_line(error)}") from error
    return _to_config(node)


# ---------------------------------------------------------------------------- building blocks
def make_env(config: TrainConfig, num_envs: int, seed: int) -> UVAAEnv:
    """An env of ``num_envs`` tasks for ``config``."""
    return UVAAEnv(
        config.scenario,
        num_envs=num_envs,
        device=config.device,
        seed=seed,
        dtype=config.torch_dtype,
        config=config.env,
    )


def build_learner(config: TrainConfig, env: UVAAEnv) -> Learner:
    """The learner of ``config.algo`` for ``env``'s sizes, seeded by ``config.seed``."""
    spec = EnvSpec(
        num_agents=env.num_agents,
        obs_dim=env.observation_dim,
        state_dim=env.state_dim,
        action_dim=ACTION_DIM,
        scenario=env.scenario,
    )
    return get_algorithm(config.algo).build(
        spec, config.learner, seed=config.seed, device=env.device, dtype=env.dtype
    )


def _outcome_metrics(
    prefix: str, reward: torch.Tensor, info: Mapping[str, torch.Tensor]
) -> dict[str, float]:
    """Mean physical outcome of a batch of slots under ``prefix/``."""
    values = {
        "reward": reward.mean(),
        "rate_bps": info["rate_bps"].mean(),
        "energy_j": info["total_energy_j"].mean(),
        "gain": info["gain"].mean(),
        "violations": info["violated_pairs"].mean(),
        "clipped_fraction": info["clipped_fraction"].mean(),
    }
    return {f"{prefix}/{name}": float(value) for name, value in values.items()}


def evaluate_on_tasks(learner: Learner, env: UVAAEnv, tasks: Task) -> dict[str, float]:
    """Deterministic actions on a fixed task set: ``eval/reward``, ``eval/rate_bps``, ..."""
    with torch.no_grad():
        observation = env.reset(task=tasks)
        output = learner.act(observation.obs, observation.state, deterministic=True)
        result = env.step(output.actions)
    return _outcome_metrics("eval", result.reward, result.info)


# ---------------------------------------------------------------------------- run directory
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


def _prepare_run_dir(config: TrainConfig, resume: bool, force: bool) -> Path:
    run_dir = config.run_dir
    if resume:
        if not (run_dir / "checkpoints" / "latest.pt").is_file():
            raise FileNotFoundError(f"cannot resume: no checkpoint in {run_dir}/checkpoints")
        return run_dir
    if run_dir.exists() and any(run_dir.iterdir()):
        if not force:
            raise FileExistsError(
                f"run directory {run_dir} exists; use --resume to continue it or --force to "
                "overwrite it"
            )
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(config_to_yaml(config))
    meta = {
        "seed": config.seed,
        "algo": config.algo,
        "version": uavcb.__version__,
        "git_commit": _git_commit(),
        "command": " ".join(sys.argv),
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "torch": torch.__version__,
    }
    (run_dir / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return run_dir


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint file; a missing or corrupt file raises ValueError naming it."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError as error:
        raise ValueError(f"checkpoint not found: {path}") from error
    except Exception as error:  # noqa: BLE001 - torch raises many types on corrupt files
        raise ValueError(f"corrupt checkpoint {path}: {type(error).__name__}") from error
    if not isinstance(checkpoint, dict) or not {"epoch", "learner"} <= checkpoint.keys():
        raise ValueError(f"corrupt checkpoint {path}: missing fields")
    return checkpoint


class _MetricsWriter:
    """metrics.csv (fixed header from the first row) and TensorBoard scalars."""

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
        with self.path.open("w", newline="") as handle:
            if self.header is None:
                return
            writer = csv.DictWriter(handle, fieldnames=self.header)
            writer.writeheader()
            writer.writerows(rows)

    def write(self, epoch: int, row: dict[str, float]) -> None:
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
        self.tensorboard.close()


# ---------------------------------------------------------------------------- memory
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
    * ``rollout_bytes``: exact size of one epoch's rollout tensors (:class:`Rollout`) [bytes].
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


# ---------------------------------------------------------------------------- the loop
def train(
    config: TrainConfig, resume: bool = False, force: bool = False, progress: bool = True
) -> Path:
    """Train ``config`` into its run directory and return the directory.

    Raises:
        FileExistsError: the run directory exists and neither ``resume`` nor ``force``.
        FileNotFoundError / ValueError: ``resume`` without a (valid) checkpoint.
    """
    torch.set_num_threads(config.num_threads)
    start_rss_mib = peak_rss_mib()
    if torch.device(config.device).type == "cuda":
        torch.cuda.reset_peak_memory_stats(config.device)
    run_dir = _prepare_run_dir(config, resume, force)
    if resume:
        saved = load_config(run_dir / "config.yaml")
        if config_to_yaml(saved) != config_to_yaml(config):
            logger.info("resuming %s with its saved config", run_dir)
        config = saved
    env = make_env(config, config.tasks_per_epoch, seed=config.seed)
    eval_env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    eval_tasks = eval_env.sample_tasks()
    learner = build_learner(config, env)

    start_epoch = 0
    summary: dict[str, Any] = {}
    if resume:
        checkpoint = load_checkpoint(run_dir / "checkpoints" / "latest.pt")
        learner.load_state_dict(checkpoint["learner"])
        env.generator.set_state(checkpoint["env_generator"])
        start_epoch = int(checkpoint["epoch"])
        summary = dict(checkpoint.get("summary", {}))
        last_eval = dict(checkpoint.get("last_eval", {}))
    else:
        summary["initial_eval"] = evaluate_on_tasks(learner, eval_env, eval_tasks)
        last_eval = {}
    (run_dir / "checkpoints").mkdir(exist_ok=True)
    metrics = _MetricsWriter(run_dir, start_epoch)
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
            with torch.no_grad():
                observation = env.reset()
                policy = learner.act(observation.obs, observation.state)
                result = env.step(policy.actions)
            rollout = Rollout(
                observation.obs,
                observation.state,
                policy.actions,
                policy.log_prob,
                result.reward,
                result.obs,
                result.state,
            )
            tock = time.perf_counter()
            losses = learner.update(rollout)
            done = time.perf_counter()
            if not rollout_bytes:  # the same every epoch: measured once
                rollout_bytes = sum(t.numel() * t.element_size() for t in rollout)
            row = _outcome_metrics("train", result.reward, result.info)
            row.update(
                {key if "/" in key else f"losses/{key}": value for key, value in losses.items()}
            )
            row["timers/rollout_s"] = tock - tick
            row["timers/update_s"] = done - tock
            row["train/episodes_per_s"] = config.tasks_per_epoch / max(done - tick, 1e-9)
            is_last = epoch == config.epochs - 1
            if epoch % config.eval_every == 0 or is_last:
                last_eval = evaluate_on_tasks(learner, eval_env, eval_tasks)
            row.update(
                {
                    key: (last_eval[key] if epoch % config.eval_every == 0 or is_last else math.nan)
                    for key in last_eval
                }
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
                _save(run_dir, config, learner, env, epoch + 1, summary, last_eval)
    finally:
        metrics.close()
        bar.close()
    summary["final_eval"] = last_eval
    summary["wall_time_s"] = time.perf_counter() - wall_start
    summary["memory"] = memory_usage(config.device, start_rss_mib, rollout_bytes)
    summary["finished"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return run_dir


def _save(
    run_dir: Path,
    config: TrainConfig,
    learner: Learner,
    env: UVAAEnv,
    epoch: int,
    summary: dict[str, Any],
    last_eval: dict[str, float],
) -> None:
    checkpoint = {
        "epoch": epoch,
        "learner": learner.state_dict(),
        "env_generator": env.generator.get_state(),
        "config": config_to_yaml(config),
        "version": uavcb.__version__,
        "summary": summary,
        "last_eval": last_eval,
    }
    directory = run_dir / "checkpoints"
    _atomic_save(checkpoint, directory / "latest.pt")
    if config.keep_checkpoints:
        _atomic_save(checkpoint, directory / f"epoch_{epoch}.pt")


def load_learner(run_dir: Path, checkpoint: str = "latest.pt") -> tuple[TrainConfig, Learner]:
    """The config and trained learner of a run directory."""
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise ValueError(f"not a run directory (no config.yaml): {run_dir}")
    config = load_config(run_dir / "config.yaml")
    state = load_checkpoint(run_dir / "checkpoints" / checkpoint)
    learner = build_learner(config, make_env(config, 1, seed=0))
    try:
        learner.load_state_dict(state["learner"])
    except (KeyError, RuntimeError, ValueError) as error:
        raise ValueError(
            f"checkpoint {run_dir / 'checkpoints' / checkpoint} does not match "
            f"its config: {str(error).splitlines()[0]}"
        ) from error
    return config, learner
