"""Train HATRPO-UCB-D from Python, then score the run next to stay on a seeded task set (the
decisions flown through the C5 safety layer, as `uavcb evaluate` does).

    python examples/train_and_evaluate.py     # UAVCB_EXAMPLE_BUDGET=tiny: the test suite's size
"""

import os

from uavcb.evaluate import deploy
from uavcb.experiments.tasks import study_task_set
from uavcb.runs import build_config, load_policy
from uavcb.runs.loop import train

TINY = os.environ.get("UAVCB_EXAMPLE_BUDGET") == "tiny"

# The same `key=value` overrides as `uavcb train --algo hatrpo-ucb-d ...`.
overrides = ["runs_dir=runs/examples", "name=train-and-evaluate", "eval_every=5"]
if TINY:
    overrides += ["epochs=2", "eval_every=1", "scenario.num_uavs=3", "tasks_per_epoch=32"]
    overrides += ["eval_tasks=32", "learner.hidden_sizes=[8,8]"]
else:
    overrides += ["epochs=30", "scenario.num_uavs=8"]
config = build_config("hatrpo-ucb-d", None, overrides)
run_dir = train(config, force=True, progress=False)  # config.yaml, metrics.csv, checkpoints/
print(f"trained {config.epochs} epochs into {run_dir}")

tasks = study_task_set(config.scenario, tasks=16 if TINY else 64, seed=7)
for source in ("stay", run_dir):
    policy = (
        load_policy(source, scenario=config.scenario) if source == "stay" else load_policy(source)
    )
    step = deploy(policy, tasks).step  # reward [T, N], info metrics [T]
    print(
        f"{str(source):<40} reward/agent {step.reward.mean().item():9.4f}  "
        f"rate {step.info['rate_bps'].mean().item() / 1e6:8.3f} Mbit/s  "
        f"energy {step.info['total_energy_j'].mean().item():8.1f} J"
    )
