"""BenchMARL task ``uavcb.integrations.benchmarl``: config, specs, BenchMARL's learners, the CLI."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch
import yaml

pytest.importorskip("benchmarl")

from benchmarl.algorithms import IppoConfig, MaddpgConfig, MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.models import MlpConfig  # noqa: E402

from uavcb.env.core import EnvConfig  # noqa: E402
from uavcb.integrations.benchmarl import (  # noqa: E402
    CONF_DIR,
    TASK_NAME,
    UVAAClass,
    UVAATask,
    UVAATaskConfig,
    evaluate_torchrl_policy,
    register,
)
from uavcb.scenario import Scenario  # noqa: E402

SMALL = {"num_uavs": 3}
ENVS = 8


def test_yaml_repeats_the_config_defaults():
    raw = yaml.safe_load((CONF_DIR / "task" / "uavcb" / "uvaa.yaml").read_text())
    assert raw.pop("defaults") == ["uavcb_uvaa_config", "_self_"]
    assert raw == dataclasses.asdict(UVAATaskConfig())
    task = UVAATask.UVAA.get_from_yaml()
    assert isinstance(task, UVAAClass) and task.config == raw


def test_bad_config_and_discrete_actions_are_refused():
    with pytest.raises(ValueError, match="num_uavs"):
        UVAATaskConfig(num_uavs=1)
    with pytest.raises(ValueError, match="observation"):
        UVAATask.UVAA.get_task(config={"observation": "pixels"}).get_env_fun(4, True, 0, "cpu")
    with pytest.raises(ValueError, match="continuous actions only"):
        UVAATask.UVAA.get_task(config=SMALL).get_env_fun(4, False, 0, "cpu")


@pytest.mark.parametrize(
    ("config", "named"),
    [
        ({"action_mode": "teleport"}, "action_mode"),
        ({"actionmode": "displacement"}, "actionmode"),
        ({"scenario_overrides": ["channel.carrier_frequency=915e6"]}, "carrier_frequency"),
        ({"env_overrides": ["reward.energy_scale=-1"]}, "energy_scale"),
    ],
)
def test_a_bad_task_config_is_refused_when_the_task_is_made(config: dict, named: str) -> None:
    with pytest.raises(ValueError, match=named):
        UVAATask.UVAA.get_task(config=config)


def test_the_task_takes_the_env_config_and_the_scenario() -> None:
    config = {
        **SMALL,
        "action_mode": "displacement",
        "observation_frame": "reference",
        "scenario_overrides": ["channel.carrier_frequency_hz=915e6"],
        "env_overrides": ["reward.energy_scale=4.0"],
    }
    task = UVAATask.UVAA.get_task(config=config)
    made = task._task_config()
    assert made.scenario().channel.carrier_frequency_hz == 915e6
    assert made.env_config().action_mode == "displacement"
    assert made.env_config().observation_frame == "reference"
    assert made.env_config().reward.energy_scale == 4.0
    env = task.get_env_fun(ENVS, True, 0, "cpu")()
    assert env.batch_size == (ENVS,)


def test_task_specs():
    task = UVAATask.UVAA.get_task(config=SMALL)
    env = task.get_env_fun(ENVS, True, 0, "cpu")()
    assert task.group_map(env) == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert task.max_steps(env) == 1 and task.state_spec(env) is None
    observation = task.observation_spec(env)
    assert list(observation.keys(True, True)) == [("uav", "observation")]
    assert observation["uav", "observation"].shape == (3, 5 + 2 * 2 + 3)
    assert ("uav", "info", "rate_bps") in task.info_spec(env).keys(True, True)
    assert task.action_spec(env)["uav", "action"].shape == (3, 4)
    assert task.supports_continuous_actions() and not task.supports_discrete_actions()


def tiny_experiment_config(tmp_path) -> ExperimentConfig:
    config = ExperimentConfig.get_from_yaml()
    for key, value in {
        "max_n_iters": 2,
        "max_n_frames": None,
        "on_policy_collected_frames_per_batch": ENVS,
        "on_policy_n_envs_per_worker": ENVS,
        "on_policy_n_minibatch_iters": 1,
        "on_policy_minibatch_size": ENVS,
        "off_policy_collected_frames_per_batch": ENVS,
        "off_policy_n_envs_per_worker": ENVS,
        "off_policy_n_optimizer_steps": 1,
        "off_policy_train_batch_size": ENVS,
        "evaluation_interval": ENVS,
        "evaluation_episodes": 4,
        "render": False,
        "loggers": [],
        "create_json": False,
        "save_folder": str(tmp_path),
    }.items():
        setattr(config, key, value)
    return config


@pytest.mark.parametrize(
    "algorithm", [MappoConfig, IppoConfig, MaddpgConfig], ids=lambda a: a.__name__
)
def test_benchmarl_learners_train_two_iterations(algorithm, tmp_path):
    experiment = Experiment(
        task=UVAATask.UVAA.get_task(config=SMALL),
        algorithm_config=algorithm.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=tiny_experiment_config(tmp_path),
    )
    experiment.run()
    assert experiment.n_iters_performed == 2 and experiment.total_frames == 2 * ENVS
    assert math.isfinite(experiment.mean_return)
    scores = evaluate_torchrl_policy(experiment.policy, num_tasks=16, scenario=Scenario(**SMALL))
    assert {"eval/reward", "eval/vs_stay", "eval/violations_decided", "eval/violations"} <= set(
        scores
    )
    assert all(math.isfinite(value) for value in scores.values())
    assert scores["eval/rate_bps"] > 0
    # deterministic: the same policy scores the same tasks the same
    assert evaluate_torchrl_policy(experiment.policy, 16, scenario=Scenario(**SMALL)) == scores


def compose(*overrides: str):
    """BenchMARL's hydra config with our task on the search path (what the CLI composes)."""
    import benchmarl
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    register()
    with initialize_config_dir(
        config_dir=str(Path(benchmarl.__file__).parent / "conf"), version_base=None
    ):
        return hydra_compose(
            "config",
            overrides=["algorithm=mappo", *overrides, f"hydra.searchpath=[file://{CONF_DIR}]"],
        )


def test_hydra_config_of_the_task():
    from benchmarl.hydra_config import load_task_config_from_hydra
    from hydra.errors import ConfigCompositionException

    config = compose("task=uavcb/uvaa", "task.num_uavs=3")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "TaskConfig python dataclass not found")
        task = load_task_config_from_hydra(config.task, TASK_NAME)
    assert isinstance(task, UVAAClass) and task.config == {
        **dataclasses.asdict(UVAATaskConfig()),
        **SMALL,
    }
    for bad in ("task.num_uavs=many", "task.bogus=1"):  # checked against UVAATaskConfig
        with pytest.raises(ConfigCompositionException):
            compose("task=uavcb/uvaa", bad)


@pytest.mark.slow
def test_hydra_cli_runs(tmp_path):
    overrides = [
        "algorithm=ippo",
        "task=uavcb/uvaa",
        "task.num_uavs=3",
        "experiment.max_n_iters=1",
        "experiment.max_n_frames=null",
        f"experiment.on_policy_collected_frames_per_batch={ENVS}",
        f"experiment.on_policy_n_envs_per_worker={ENVS}",
        f"experiment.on_policy_minibatch_size={ENVS}",
        "experiment.on_policy_n_minibatch_iters=1",
        "experiment.evaluation=false",
        "experiment.render=false",
        "experiment.loggers=[csv]",
        f"hydra.run.dir={tmp_path}",
    ]
    command = [sys.executable, "-m", "uavcb.integrations.benchmarl", *overrides]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(tmp_path.glob("ippo_uvaa_mlp_*"))  # the experiment's folder


def test_register_is_idempotent():
    from benchmarl.environments import task_config_registry

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register()
        register()
    assert task_config_registry[TASK_NAME] is UVAATask.UVAA


def test_a_parameter_free_policy_is_scored() -> None:
    """A constant policy (no parameters: no device to read from them) is scored on the CPU."""
    from tensordict.nn import TensorDictModule

    def centre(observation: torch.Tensor) -> torch.Tensor:
        return torch.full((*observation.shape[:-1], 4), 0.5)

    constant = TensorDictModule(
        centre, in_keys=[("uav", "observation")], out_keys=[("uav", "action")]
    )
    scores = evaluate_torchrl_policy(constant, num_tasks=8, scenario=Scenario(**SMALL))
    assert math.isfinite(scores["eval/reward"]) and scores["eval/rate_bps"] > 0
    # the protocol's safety layer separates the UAVs the constant policy sends to one point
    assert scores["eval/violations_decided"] > 0 and scores["eval/violations"] == 0
    raw = evaluate_torchrl_policy(constant, 8, scenario=Scenario(**SMALL), protocol="raw")
    assert raw["eval/violations"] == raw["eval/violations_decided"] > 0
    # one protocol: the same numbers as uavcb.evaluate.score of the same callable
    from uavcb.evaluate import score
    from uavcb.runs import baseline_config

    config = dataclasses.replace(
        baseline_config("stay", Scenario(**SMALL)), env=EnvConfig(), eval_tasks=8
    )
    expected = score(lambda observation: centre(observation.obs), config)
    assert scores["eval/reward"] == pytest.approx(expected["eval/reward"], rel=1e-5)
