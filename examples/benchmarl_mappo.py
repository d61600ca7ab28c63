"""BenchMARL's MAPPO on the UVAA task (uavcb.integrations.benchmarl), scored on the fixed task set
that `uavcb train` evaluates on. BenchMARL writes its experiment folder in the working directory.

    python examples/benchmarl_mappo.py        # UAVCB_EXAMPLE_BUDGET=tiny: the test suite's size
"""

import os

from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from uavcb.integrations.benchmarl import UVAATask, evaluate_torchrl_policy
from uavcb.scenario import Scenario

TINY = os.environ.get("UAVCB_EXAMPLE_BUDGET") == "tiny"
NUM_UAVS, FRAMES = 4, 64 if TINY else 2000

config = ExperimentConfig.get_from_yaml()
config.max_n_iters, config.max_n_frames = (2 if TINY else 20), None
config.on_policy_collected_frames_per_batch = config.on_policy_n_envs_per_worker = FRAMES
config.on_policy_minibatch_size, config.on_policy_n_minibatch_iters = 64, 1 if TINY else 4
config.evaluation, config.render, config.loggers = False, False, []
experiment = Experiment(
    task=UVAATask.UVAA.get_task(config={"num_uavs": NUM_UAVS}),
    algorithm_config=MappoConfig.get_from_yaml(),
    model_config=MlpConfig.get_from_yaml(),
    critic_model_config=MlpConfig.get_from_yaml(),
    seed=0,
    config=config,
)
experiment.run()
scores = evaluate_torchrl_policy(
    experiment.policy, num_tasks=32 if TINY else 256, scenario=Scenario(num_uavs=NUM_UAVS)
)
for key, value in scores.items():
    print(f"{key:<32} {value:12.4f}")
