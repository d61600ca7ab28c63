"""Runs: the config of a run (:mod:`.config`), its directory (:mod:`.store`), the training loop
(:mod:`.loop`) and the deployed policy of a run or a fixed baseline (:mod:`.policy`)."""

from uavcb.runs.config import (
    RUN_BUDGETS,
    ConfigError,
    TrainConfig,
    build_config,
    build_learner,
    config_to_yaml,
    load_config,
    make_env,
    resume_request,
)
from uavcb.runs.loop import evaluate_on_tasks, train, train_batches, train_runs
from uavcb.runs.policy import (
    FIXED_POLICIES,
    DeterministicPolicy,
    baseline_config,
    baseline_like,
    load_learner,
    load_policy,
)
from uavcb.runs.store import memory_usage, peak_rss_mib

__all__ = [
    "FIXED_POLICIES",
    "RUN_BUDGETS",
    "ConfigError",
    "DeterministicPolicy",
    "TrainConfig",
    "baseline_config",
    "baseline_like",
    "build_config",
    "build_learner",
    "config_to_yaml",
    "evaluate_on_tasks",
    "load_config",
    "load_learner",
    "load_policy",
    "make_env",
    "memory_usage",
    "peak_rss_mib",
    "resume_request",
    "train",
    "train_batches",
    "train_runs",
]
