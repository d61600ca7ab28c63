"""An outside check of our learners: BenchMARL's MAPPO, IPPO and MADDPG on the same env and the
same number of episodes as our quick sweep, scored on the same fixed task set.

Budget: 200 iterations x 200 tasks = 40,000 one-slot episodes (``uavcb reproduce convergence
--preset quick``: 200 epochs x 200 tasks), N = 16, enhanced observation. BenchMARL's defaults
(``base_experiment.yaml``, the algorithm's yaml, 256 x 256 tanh MLPs, lr 5e-5) except what the
budget fixes: 200 tasks collected per iteration, PPO minibatches of those 200 (45 passes, the
default), MADDPG 50 optimiser steps of 128 per iteration (the default 1000 would take hours on
one core). The trained policy is then scored by
:func:`uavcb.integrations.benchmarl.evaluate_torchrl_policy`: deterministic actions on the 256
tasks of seed 12345, as ``uavcb train`` scores its learners (``eval/reward``).

    python benchmarks/benchmarl_quick.py --algo mappo [--frames 40000] [--seed 0] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from benchmarl.algorithms import IppoConfig, MaddpgConfig, MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from uavcb.integrations.benchmarl import UVAATask, evaluate_torchrl_policy

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "maddpg": MaddpgConfig}
TASKS_PER_ITERATION = 200


def experiment_config(frames: int, out: Path) -> ExperimentConfig:
    """BenchMARL's default experiment with our budget."""
    config = ExperimentConfig.get_from_yaml()
    for key, value in {
        "max_n_frames": frames,
        "on_policy_collected_frames_per_batch": TASKS_PER_ITERATION,
        "on_policy_n_envs_per_worker": TASKS_PER_ITERATION,
        "on_policy_minibatch_size": TASKS_PER_ITERATION,
        "off_policy_collected_frames_per_batch": TASKS_PER_ITERATION,
        "off_policy_n_envs_per_worker": TASKS_PER_ITERATION,
        "off_policy_n_optimizer_steps": 50,
        "evaluation_interval": 40 * TASKS_PER_ITERATION,
        "evaluation_episodes": 256,
        "render": False,
        "loggers": ["csv"],
        "save_folder": str(out),
    }.items():
        setattr(config, key, value)
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=sorted(ALGORITHMS), required=True)
    parser.add_argument("--frames", type=int, default=200 * TASKS_PER_ITERATION)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/benchmarl-quick"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    experiment = Experiment(
        task=UVAATask.UVAA.get_from_yaml(),
        algorithm_config=ALGORITHMS[args.algo].get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=experiment_config(args.frames, args.out),
    )
    experiment.run()
    summary = {
        "algo": args.algo,
        "seed": args.seed,
        "episodes": experiment.total_frames,
        "iterations": experiment.n_iters_performed,
        "wall_s": round(time.perf_counter() - start, 1),
        "final_train_mean_return": float(experiment.mean_return),
        "task_set": "run-eval",
        "protocol": "raw",  # as the committed results: no safety layer
        **evaluate_torchrl_policy(experiment.policy, protocol="raw"),
    }
    (args.out / f"{args.algo}-seed{args.seed}.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
