"""The UVAA game as a BenchMARL task, so BenchMARL's learners (MAPPO, IPPO, MADDPG, MASAC, ...)
train on it.

BenchMARL's pattern: a :class:`UVAATask` enum (one member, ``UVAA``) whose associated
:class:`UVAAClass` builds the env, here the native batched TorchRL env of
:mod:`uavcb.env.torchrl` (one agent group ``"uav"``, continuous actions, one step per episode).
BenchMARL's models read ``("uav", "observation")``; the agent's global state and the info stay in
the env's data (``info`` is logged by BenchMARL under ``collection/uav/info/...``).

From Python::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from uavcb.integrations.benchmarl import UVAATask

    experiment = Experiment(
        task=UVAATask.UVAA.get_from_yaml(),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=ExperimentConfig.get_from_yaml(),
    )
    experiment.run()

From the shell, BenchMARL's hydra CLI with this task registered::

    python -m uavcb.integrations.benchmarl algorithm=mappo task=uavcb/uvaa task.num_uavs=8

:func:`evaluate_torchrl_policy` scores a trained policy under the scoring protocol
(:mod:`uavcb.runs.scoring`) on the ``run-eval`` task set, as ``uavcb evaluate`` scores a run.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml
from benchmarl.environments import Task, TaskClass, task_config_registry
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from uavcb.env.core import EnvConfig, Observation, UVAAEnv
from uavcb.env.torchrl import GROUP, make_torchrl_env
from uavcb.runs.config import override
from uavcb.runs.policy import deployed_env
from uavcb.runs.scoring import PROTOCOLS, score_tasks
from uavcb.scenario import Scenario

__all__ = [
    "TASK_NAME",
    "UVAATaskConfig",
    "UVAAClass",
    "UVAATask",
    "evaluate_torchrl_policy",
    "register",
    "main",
]

TASK_NAME = "uavcb/uvaa"
"""The task's name in BenchMARL's hydra CLI (``task=uavcb/uvaa``)."""

CONF_DIR = Path(__file__).resolve().parent / "conf"
"""Hydra search path holding ``task/uavcb/uvaa.yaml``."""


@dataclass(kw_only=True)
class UVAATaskConfig:
    """What BenchMARL's task builds: the scenario with N UAVs and the env's config, both
    validated when the config is made (a bad value raises ``ValueError`` naming its key).

    Not frozen: hydra merges the yaml into this schema, which OmegaConf 2.3 refuses for frozen
    dataclasses."""

    num_uavs: int = 16
    """Number N of UAVs (agents)."""
    observation: str = "enhanced"
    """Local observation: 'enhanced' (paper Eq. 10) or 'plain' (Cartesian, ablation)."""
    observation_frame: str = "bs"
    """Frame of the enhanced observation's angles: 'bs' (the paper's) or 'reference'."""
    action_mode: str = "absolute"
    """What an action means: 'absolute' (the paper's target, Eq. 11) or 'displacement'."""
    global_state: str = "agent_specific"
    """Kind of ``("uav", "global_state")``: 'agent_specific', 'ep' or 'fp'."""
    terminal_observation: bool = False
    """Compute the observation after the (terminal) step instead of zeros."""
    scenario_overrides: list[str] = field(default_factory=list)
    """``key=value`` overrides of the scenario (``uavcb train --show-config`` lists its keys
    under ``scenario.``), e.g. ``channel.carrier_frequency_hz=915e6``."""
    env_overrides: list[str] = field(default_factory=list)
    """``key=value`` overrides of the env config (keys under ``env.``), e.g.
    ``reward.energy_scale=4.0``."""

    def __post_init__(self) -> None:
        self.scenario()
        self.env_config()

    def scenario(self) -> Scenario:
        """The paper's scenario with ``num_uavs`` UAVs and the scenario overrides."""
        return override(Scenario(num_uavs=self.num_uavs), self.scenario_overrides)

    def env_config(self) -> EnvConfig:
        """The env's observation, action mode and global state, with the env overrides."""
        config = EnvConfig(
            observation=self.observation,
            observation_frame=self.observation_frame,
            action_mode=self.action_mode,
            global_state=self.global_state,
        )
        return override(config, self.env_overrides)


class UVAAClass(TaskClass):
    """BenchMARL's view of the UVAA game (:class:`UVAATask` builds it with a config dict, which
    is validated here: an unknown key or a bad value raises ``ValueError`` naming it)."""

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name, config)
        self._task_config()

    def _task_config(self) -> UVAATaskConfig:
        known = {item.name for item in dataclasses.fields(UVAATaskConfig)}
        unknown = sorted(set(self.config) - known)
        if unknown:
            raise ValueError(
                f"unknown UVAA task key(s) {', '.join(unknown)}; valid: {', '.join(sorted(known))}"
            )
        return UVAATaskConfig(**self.config)

    def get_env_fun(
        self,
        num_envs: int,
        continuous_actions: bool,
        seed: int | None,
        device: torch.device | str,
    ) -> Callable[[], EnvBase]:
        """A function building ``num_envs`` tasks as one batched TorchRL env on ``device``."""
        if not continuous_actions:
            raise ValueError("the UVAA task has continuous actions only: choose such an algorithm")
        config = self._task_config()
        return lambda: make_torchrl_env(
            num_envs,
            seed=seed,
            device=device,
            scenario=config.scenario(),
            config=config.env_config(),
            terminal_observation=config.terminal_observation,
        )

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        """One slot per episode."""
        return 1

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        """``("uav", "observation")`` only: what BenchMARL's models read."""
        return _group_entry(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite:
        """``("uav", "info")``: the fixed info schema of :mod:`uavcb.env.schema`."""
        return _group_entry(env, "info")

    def state_spec(self, env: EnvBase) -> None:
        """No root-level state: BenchMARL's centralised critics read every agent's observation."""
        return None

    def action_mask_spec(self, env: EnvBase) -> None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "uavcb"


def _group_entry(env: EnvBase, key: str) -> Composite:
    """The unbatched spec of ``("uav", key)`` alone."""
    group = env.full_observation_spec_unbatched[GROUP]
    return Composite(
        {GROUP: Composite({key: group[key].clone()}, shape=group.shape, device=group.device)},
        device=group.device,
    )


class UVAATask(Task):
    """BenchMARL's enum of this environment's tasks."""

    UVAA = None

    @staticmethod
    def associated_class() -> type[UVAAClass]:
        return UVAAClass

    def get_from_yaml(self, path: str | None = None) -> UVAAClass:
        """The task with its config read (and checked) from ``path``, by default
        ``uavcb/integrations/conf/task/uavcb/uvaa.yaml``."""
        default = CONF_DIR / "task" / f"{TASK_NAME}.yaml"
        raw = yaml.safe_load(Path(path or default).read_text()) or {}
        raw.pop("defaults", None)
        config = UVAATaskConfig(**raw)
        return self.get_task(config=dataclasses.asdict(config))


def evaluate_torchrl_policy(
    policy: TensorDictModuleBase,
    num_tasks: int = 256,
    seed: int = 12345,
    scenario: Scenario | None = None,
    config: EnvConfig | None = None,
    protocol: str = "deployed",
) -> dict[str, float]:
    """A BenchMARL (or any TorchRL) policy under the scoring protocol
    (:func:`~uavcb.runs.scoring.score_tasks`) on the ``run-eval`` task set.

    The tasks are the ``num_tasks`` first draws of a core env seeded with ``seed``: with the
    defaults, the evaluation tasks of ``uavcb train`` (``eval_tasks=256``, ``eval_seed=12345``).

    Args:
        policy: reads ``("uav", "observation")`` ``[T, N, O]``, writes ``("uav", "action")``
            ``[T, N, 4]`` in [0, 1] (e.g. ``experiment.policy``); parameter-free included.
        num_tasks: number T of tasks.
        seed: seed of the task set.
        scenario: physical scenario; ``None`` = the paper's.
        config: the env's observation and global state; ``None`` = HATRPO-UCB's.
        protocol: ``deployed`` (C5 safety layer on, hover error expected: what ``uavcb
            evaluate`` reports) or ``raw`` (``config`` as given, as the training curve
            ``eval/*``), :data:`~uavcb.runs.scoring.PROTOCOLS`.

    Returns:
        :func:`~uavcb.runs.scoring.score_tasks`'s ``eval/*`` means: reward (over tasks and
        agents, paper Eq. 14), ``vs_stay``, rate, energy (total per task), gain, violations
        decided and flown, the safety layer's energy and displacement.

    Raises:
        ValueError: an unknown protocol.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {sorted(PROTOCOLS)}, got {protocol!r}")
    config = EnvConfig() if config is None else config
    if protocol == "deployed":
        config = deployed_env(config)
    device = next((parameter.device for parameter in policy.parameters()), torch.device("cpu"))
    env = UVAAEnv(scenario, num_envs=num_tasks, device=device, seed=seed, config=config)

    def act(observation: Observation) -> torch.Tensor:
        tensordict = TensorDict(
            {
                GROUP: TensorDict(
                    {"observation": observation.obs}, batch_size=observation.obs.shape[:2]
                )
            },
            batch_size=[num_tasks],
            device=device,
        )
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return policy(tensordict).get((GROUP, "action"))

    return score_tasks(act, env, env.sample_tasks())


def register() -> None:
    """Make ``task=uavcb/uvaa`` known to BenchMARL's hydra CLI: the task in BenchMARL's registry
    and its config schema in hydra's ConfigStore (as ``uavcb_uvaa_config``)."""
    from hydra.core.config_store import ConfigStore

    task_config_registry[TASK_NAME] = UVAATask.UVAA
    ConfigStore.instance().store(
        name=f"{TASK_NAME.replace('/', '_')}_config", group="task", node=UVAATaskConfig
    )


def main(argv: Sequence[str] | None = None) -> None:
    """BenchMARL's hydra CLI (``benchmarl/run.py``) with this task registered and on the search
    path: ``python -m uavcb.integrations.benchmarl algorithm=mappo task=uavcb/uvaa``."""
    from benchmarl.run import hydra_experiment

    register()
    arguments = list(sys.argv[1:] if argv is None else argv)
    sys.argv = [sys.argv[0], *arguments, f"hydra.searchpath=[file://{CONF_DIR}]"]
    with warnings.catch_warnings():
        # BenchMARL looks for a TaskConfig inside its own package only; hydra has already
        # checked the task's config against UVAATaskConfig.
        warnings.filterwarnings("ignore", "TaskConfig python dataclass not found")
        hydra_experiment()


if __name__ == "__main__":
    main()
