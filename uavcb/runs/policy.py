"""Deployed decisions: a fixed baseline or a trained run as one deterministic policy.

Every study and ``uavcb evaluate`` gets its decision rule from :func:`load_policy`, so a
formation and a learned policy are used the same way: ``policy(observation) -> actions``. A
deployed policy acts in an env with the C5 safety layer on (:meth:`DeterministicPolicy.make_env`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import torch
from torch import Tensor

from uavcb.algos.base import Learner
from uavcb.env.actions import ActionMap
from uavcb.env.core import EnvConfig, Observation, Task, UVAAEnv
from uavcb.env.safety import separate_actions
from uavcb.registry import ALGORITHMS
from uavcb.runs.config import TrainConfig, build_config, build_learner, load_config, make_env
from uavcb.runs.store import CHECKPOINT, load_checkpoint
from uavcb.scenario import Scenario
from uavcb.validation import InputError

__all__ = [
    "FIXED_POLICIES",
    "DeterministicPolicy",
    "baseline_config",
    "baseline_like",
    "deployed_env",
    "load_learner",
    "load_policy",
]

FIXED_POLICIES: tuple[str, ...] = tuple(
    name for name, spec in ALGORITHMS.items() if not spec.trainable
)
"""Registry names of the fixed (non-trainable) policies: the geometric formations and stay."""


@dataclass(frozen=True)
class DeterministicPolicy:
    """A decision rule with deterministic actions, and the run config it acts in."""

    name: str
    """The source it was loaded from: a fixed policy's name or the run directory."""
    config: TrainConfig
    """Its config: scenario, env (observation, global state), dtype, device."""
    learner: Learner
    """The learner (or formation) that acts."""

    @property
    def algo(self) -> str:
        """The registry name of the algorithm."""
        return self.config.algo

    @torch.no_grad()
    def __call__(self, observation: Observation) -> Tensor:
        """Actions ``[B, N, 4]`` in [0, 1] for observations ``([B, N, O], [B, N, S])``."""
        return self.learner.act(observation.obs, observation.state, deterministic=True).actions

    def absolute_actions(self, tasks: Task, *, deployed: bool = False) -> Tensor:
        """``[T, N, 4]`` float64 absolute actions (the decided targets mapped onto the flight
        box, paper Eq. 11, and the weights) of this policy's deterministic decisions on the T
        ``tasks``, taken in its own env (observation, action mode, dtype): the common decision
        variables of policies and optimisers (:class:`~uavcb.optimise.BatchObjective`).
        ``deployed`` projects them onto C5 (:func:`~uavcb.env.safety.separate_actions`, the
        config's safety settings); else they are the decisions before any safety layer."""
        env = self.make_env(tasks.start_positions.shape[0], seed=self.config.eval_seed)
        targets, weights = env.actions_to_targets(self(env.reset(task=tasks)).clamp(0.0, 1.0))
        absolute = ActionMap(self.config.scenario)
        actions = absolute.actions(targets.double().cpu(), weights.double().cpu())
        return self.deployed_actions(actions) if deployed else actions

    def deployed_actions(self, actions: Tensor) -> Tensor:
        """``[T, N, 4]`` absolute ``actions`` projected onto C5 as this policy is deployed
        (:func:`~uavcb.env.safety.separate_actions` with the config's safety settings)."""
        return separate_actions(actions, self.config.scenario, self.config.env.safety)

    def make_env(self, num_envs: int, seed: int, *, deployed: bool = True) -> UVAAEnv:
        """An env of ``num_envs`` tasks in which this policy acts: ``deployed`` with the C5
        safety layer on (:attr:`~uavcb.env.core.EnvConfig.enforce_separation`) and the hover
        error in its closed-form expectation (:attr:`~uavcb.env.core.EnvConfig.hover_error`),
        else in its config's env as trained."""
        config = self.config
        if deployed:
            config = replace(config, env=deployed_env(config.env))
        return make_env(config, num_envs, seed)


def deployed_env(config: EnvConfig) -> EnvConfig:
    """``config`` as every deployed decision is scored: the C5 safety layer on, the hover error
    in its closed-form expectation."""
    return replace(config, enforce_separation=True, hover_error="expected")


def baseline_config(name: str, scenario: Scenario | None = None) -> TrainConfig:
    """The config of a fixed (non-trainable) registry entry, optionally on ``scenario``."""
    if name not in FIXED_POLICIES:
        raise InputError(f"baseline must be one of {sorted(FIXED_POLICIES)}, got {name!r}")
    config = build_config(name, for_training=False)
    return config if scenario is None else replace(config, scenario=scenario)


def baseline_like(name: str, reference: TrainConfig) -> DeterministicPolicy:
    """The fixed policy ``name`` on ``reference``'s fixed evaluation task set: its scenario,
    the env settings that score and draw the tasks (reward, initial weights, safety layer),
    dtype, device, ``eval_tasks`` and ``eval_seed``, so that its outcome compares with the run's
    ``eval/*``. Everything about how it acts (global state, action mode and maps) stays the
    baseline's, so that LAA and RAA reach their formation whatever mode the run acts in.
    """
    base = baseline_config(name)
    env = replace(
        base.env,
        reward=reference.env.reward,
        initial_weights=reference.env.initial_weights,
        enforce_separation=reference.env.enforce_separation,
        safety=reference.env.safety,
    )
    config = replace(
        base,
        scenario=reference.scenario,
        env=env,
        dtype=reference.dtype,
        device=reference.device,
        eval_tasks=reference.eval_tasks,
        eval_seed=reference.eval_seed,
    )
    return DeterministicPolicy(name, config, build_learner(config, make_env(config, 1, 0)))


def load_learner(run_dir: Path, checkpoint: str = CHECKPOINT) -> tuple[TrainConfig, Learner]:
    """The config and trained learner of a run directory.

    Raises:
        InputError: not a run directory, a corrupt config or checkpoint, or a checkpoint that
            does not fit its config (one line naming the file).
    """
    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise InputError(f"not a run directory (no config.yaml): {run_dir}")
    config = load_config(run_dir / "config.yaml")
    path = run_dir / "checkpoints" / checkpoint
    state = load_checkpoint(path)
    learner = build_learner(config, make_env(config, 1, seed=0))
    try:
        learner.load_state_dict(state["learner"])
    except (KeyError, RuntimeError, ValueError) as error:
        raise InputError(
            f"checkpoint {path} does not match its config: {str(error).splitlines()[0]}"
        ) from error
    return config, learner


def load_policy(
    source: str | Path,
    *,
    scenario: Scenario | None = None,
    env_config: EnvConfig | None = None,
    dtype: str | None = None,
) -> DeterministicPolicy:
    """The deterministic policy of ``source``.

    Args:
        source: a fixed policy's name (``"laa"``, ``"raa"``, ``"stay"``; any case) or a run
            directory.
        scenario: the scenario of a fixed policy (default the paper's).
        env_config: the env config of a fixed policy (default its registry entry's).
        dtype: ``"float32"`` or ``"float64"`` for a fixed policy (default float32). A trained
            run always acts in its own saved scenario, env and dtype; giving any of the three
            with a run directory is an error.

    Raises:
        InputError: ``source`` is neither a fixed policy nor a run directory, or a run
            directory does not load (one line).
    """
    name = str(source)
    if name.lower() in FIXED_POLICIES:
        config = baseline_config(name.lower(), scenario)
        if env_config is not None:
            config = replace(config, env=env_config)
        if dtype is not None:
            config = replace(config, dtype=dtype)
        return DeterministicPolicy(
            name.lower(), config, build_learner(config, make_env(config, 1, 0))
        )
    if not Path(source).is_dir():
        raise InputError(
            f"policy must be one of {sorted(FIXED_POLICIES)} or a run directory, got {name!r}"
        )
    given = [
        key
        for key, value in (("scenario", scenario), ("env_config", env_config), ("dtype", dtype))
        if value is not None
    ]
    if given:
        raise InputError(
            f"a trained run acts in its own saved config; do not give {', '.join(given)}"
        )
    config, learner = load_learner(Path(source))
    return DeterministicPolicy(name, config, learner)
